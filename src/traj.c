// Trajectory container and its CSV reader/writer (docs/formats.md, "Trajectory CSV").
#include "tailbeat/traj.h"

#include <ctype.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>

#include "csv.h"
#include "outfile.h"

static const char *const COL_NAMES[TB_NCOL] = {
    "t", "x", "y", "psi", "u", "v", "r", "alpha", "beta", "fhx", "fhy", "mhz",
    "px", "py", "ok", "area_px", "peak",
};

const char *tb_col_name(tb_col c) { return (c >= 0 && c < TB_NCOL) ? COL_NAMES[c] : "?"; }

tb_status tb_traj_init(tb_traj *tr, unsigned mask)
{
    memset(tr, 0, sizeof *tr);
    mask |= 1u << TB_COL_T | 1u << TB_COL_X | 1u << TB_COL_Y;
    for (int c = 0; c < TB_NCOL; c++)
        if (mask & (1u << c)) {
            tr->col[c] = malloc(sizeof(double));
            if (!tr->col[c]) { tb_traj_free(tr); return tb_fail(TB_ERR_NOMEM, "trajectory: out of memory"); }
        }
    tr->cap = 1;
    return TB_OK;
}

void tb_traj_free(tb_traj *tr)
{
    if (!tr) return;
    for (int c = 0; c < TB_NCOL; c++) free(tr->col[c]);
    for (int i = 0; i < tr->nmeta; i++) { free(tr->meta_key[i]); free(tr->meta_val[i]); }
    memset(tr, 0, sizeof *tr);
}

tb_status tb_traj_reserve(tb_traj *tr, size_t n)
{
    if (n <= tr->cap) return TB_OK;
    size_t ncap = tr->cap ? tr->cap : 16;
    while (ncap < n) ncap *= 2;
    for (int c = 0; c < TB_NCOL; c++) {
        if (!tr->col[c]) continue;
        double *p = realloc(tr->col[c], ncap * sizeof(double));
        if (!p) return tb_fail(TB_ERR_NOMEM, "trajectory: out of memory for %zu samples", ncap);
        tr->col[c] = p;
    }
    tr->cap = ncap;
    return TB_OK;
}

tb_status tb_traj_push(tb_traj *tr, const double row[TB_NCOL])
{
    tb_status st = tb_traj_reserve(tr, tr->n + 1);
    if (st) return st;
    for (int c = 0; c < TB_NCOL; c++)
        if (tr->col[c]) tr->col[c][tr->n] = row[c];
    tr->n++;
    return TB_OK;
}

tb_status tb_traj_add_col(tb_traj *tr, tb_col c)
{
    if (tr->col[c]) return TB_OK;
    size_t cap = tr->cap ? tr->cap : 1;
    tr->col[c] = malloc(cap * sizeof(double));
    if (!tr->col[c]) return tb_fail(TB_ERR_NOMEM, "trajectory: out of memory");
    for (size_t i = 0; i < tr->n; i++) tr->col[c][i] = NAN;
    return TB_OK;
}

int tb_traj_valid(const tb_traj *tr, size_t i)
{
    if (tr->col[TB_COL_OK] && !(tr->col[TB_COL_OK][i] > 0.5)) return 0;
    return isfinite(tr->col[TB_COL_X][i]) && isfinite(tr->col[TB_COL_Y][i]);
}

tb_status tb_traj_set_meta(tb_traj *tr, const char *key, const char *val)
{
    for (int i = 0; i < tr->nmeta; i++)
        if (strcmp(tr->meta_key[i], key) == 0) {
            char *v = strdup(val);
            if (!v) return TB_ERR_NOMEM;
            free(tr->meta_val[i]);
            tr->meta_val[i] = v;
            return TB_OK;
        }
    if (tr->nmeta == TB_TRAJ_MAX_META) return tb_fail(TB_ERR_INPUT, "trajectory: more than %d metadata keys", TB_TRAJ_MAX_META);
    tr->meta_key[tr->nmeta] = strdup(key);
    tr->meta_val[tr->nmeta] = strdup(val);
    if (!tr->meta_key[tr->nmeta] || !tr->meta_val[tr->nmeta]) return TB_ERR_NOMEM;
    tr->nmeta++;
    return TB_OK;
}

tb_status tb_traj_set_meta_num(tb_traj *tr, const char *key, double val)
{
    char buf[64];
    snprintf(buf, sizeof buf, "%.17g", val);
    return tb_traj_set_meta(tr, key, buf);
}

const char *tb_traj_meta(const tb_traj *tr, const char *key)
{
    for (int i = 0; i < tr->nmeta; i++)
        if (strcmp(tr->meta_key[i], key) == 0) return tr->meta_val[i];
    return NULL;
}

tb_status tb_traj_meta_num(const tb_traj *tr, const char *key, double fallback, double *out)
{
    const char *s = tb_traj_meta(tr, key);
    if (!s || !*s) { *out = fallback; return TB_OK; }
    if (!tb_parse_double(s, out) || isnan(*out))
        return tb_fail(TB_ERR_INPUT, "metadata '%s' is not a number: '%.40s'%s", key, s, tb_number_note(s));
    return TB_OK;
}

static tb_status read_traj(const char *path, bool pixels_ok, tb_traj *out);

static bool is_coord(int k) { return k == TB_COL_X || k == TB_COL_Y || k == TB_COL_PX || k == TB_COL_PY; }

// A coordinate field: empty is a missing value (NaN, *odd false); "nan",
// "inf" or a number beyond double range (1e999) is no value either but
// stands for one only where `ok` says the sample is missing (*odd true, the
// caller decides); anything else not a decimal number is an error.
static tb_status coord_field(const tb_csv *c, int col, double *out, bool *odd)
{
    const char *s = tb_csv_str(c, col);
    *odd = false;
    *out = NAN;
    if (!s[0]) return TB_OK;
    if (tb_parse_double(s, out)) {
        *odd = isnan(*out);
        return TB_OK;
    }
    const char *p = s + (*s == '+' || *s == '-');
    char *end;
    double v = strtod(s, &end);
    while (*end && isspace((unsigned char)*end)) end++;
    bool hex = p[0] == '0' && (p[1] == 'x' || p[1] == 'X');
    if (!*end && isinf(v) && !hex) {
        *odd = true;
        *out = NAN;
        return TB_OK;
    }
    return tb_csv_num(c, col, true, out);
}

tb_status tb_traj_read(const char *path, tb_traj *out) { return read_traj(path, false, out); }

tb_status tb_traj_read_pixels(const char *path, tb_traj *out) { return read_traj(path, true, out); }

static tb_status read_traj(const char *path, bool pixels_ok, tb_traj *out)
{
    tb_csv c;
    tb_status st = tb_csv_open(&c, path);
    if (st) return st;
    int idx[TB_NCOL];
    unsigned mask = 0;
    for (int k = 0; k < TB_NCOL; k++) {
        idx[k] = tb_csv_col(&c, COL_NAMES[k]);
        if (idx[k] >= 0) mask |= 1u << k;
    }
    // x, y may be left out by a file of image positions that is to be calibrated.
    bool pixels = pixels_ok && idx[TB_COL_PX] >= 0 && idx[TB_COL_PY] >= 0;
    for (int k = TB_COL_T; k <= TB_COL_Y; k++)
        if (idx[k] < 0 && !(pixels && k != TB_COL_T)) {
            int line = c.line;
            tb_csv_close(&c);
            return tb_fail(TB_ERR_INPUT, "%s:%d: required column '%s' missing", path, line, COL_NAMES[k]);
        }
    if ((st = tb_traj_init(out, mask))) { tb_csv_close(&c); return st; }
    for (int i = 0; i < c.nmeta && st == TB_OK; i++) st = tb_traj_set_meta(out, c.meta_key[i], c.meta_val[i]);
    double row[TB_NCOL];
    bool eof = false;
    while (st == TB_OK) {
        if ((st = tb_csv_next(&c, &eof)) || eof) break;
        int odd_col = -1; // a coordinate given as nan, inf or out of range
        for (int k = 0; k < TB_NCOL && st == TB_OK; k++) {
            row[k] = NAN;
            if (idx[k] < 0) continue;
            bool odd = false;
            if (is_coord(k)) st = coord_field(&c, idx[k], &row[k], &odd);
            else st = tb_csv_num(&c, idx[k], k != TB_COL_T, &row[k]);
            if (odd && odd_col < 0) odd_col = k;
        }
        if (st) break;
        // Such a coordinate is a missing sample where the file says so
        // (ok = 0); elsewhere it would be a guess, so it is an error.
        if (odd_col >= 0 && !(idx[TB_COL_OK] >= 0 && row[TB_COL_OK] == 0)) {
            st = tb_fail(TB_ERR_INPUT, "%s:%d: %s is '%.40s', not a finite number; a missing sample has %s",
                         path, c.line, COL_NAMES[odd_col], tb_csv_str(&c, idx[odd_col]),
                         idx[TB_COL_OK] >= 0 ? "ok = 0" : "empty fields (or an ok column with 0)");
            break;
        }
        if (out->n > 0 && !(row[TB_COL_T] > out->col[TB_COL_T][out->n - 1])) {
            st = tb_fail(TB_ERR_INPUT, "%s:%d: time %.9g is not after the previous %.9g (times must increase)",
                         path, c.line, row[TB_COL_T], out->col[TB_COL_T][out->n - 1]);
            break;
        }
        if (idx[TB_COL_OK] >= 0 && !isnan(row[TB_COL_OK]) && row[TB_COL_OK] != 0 && row[TB_COL_OK] != 1) {
            st = tb_fail(TB_ERR_INPUT, "%s:%d: ok must be 0 or 1, got %g", path, c.line, row[TB_COL_OK]);
            break;
        }
        // A missing x or y leaves the sample without a position (never
        // guessed); `ok` keeps what the file says, since an uncalibrated track
        // has detections (px, py, ok = 1) but no pool coordinates.
        if (!isfinite(row[TB_COL_X]) || !isfinite(row[TB_COL_Y])) row[TB_COL_X] = row[TB_COL_Y] = NAN;
        if (idx[TB_COL_OK] >= 0 && isnan(row[TB_COL_OK])) row[TB_COL_OK] = isfinite(row[TB_COL_X]) ? 1 : 0;
        st = tb_traj_push(out, row);
    }
    tb_csv_close(&c);
    if (st == TB_OK && out->n == 0) st = tb_fail(TB_ERR_INPUT, "%s: no data rows", path);
    if (st) tb_traj_free(out);
    return st;
}

static void put_num(FILE *f, double v)
{
    if (isfinite(v)) fprintf(f, "%.10g", v);
}

tb_status tb_traj_write(FILE *f, const tb_traj *tr)
{
    for (int i = 0; i < tr->nmeta; i++) fprintf(f, "# %s: %s\n", tr->meta_key[i], tr->meta_val[i]);
    int first = 1;
    for (int k = 0; k < TB_NCOL; k++)
        if (tr->col[k]) { fprintf(f, "%s%s", first ? "" : ",", COL_NAMES[k]); first = 0; }
    fputc('\n', f);
    for (size_t i = 0; i < tr->n; i++) {
        first = 1;
        for (int k = 0; k < TB_NCOL; k++) {
            if (!tr->col[k]) continue;
            if (!first) fputc(',', f);
            first = 0;
            if (k == TB_COL_OK) fprintf(f, "%d", tr->col[k][i] > 0.5);
            else put_num(f, tr->col[k][i]);
        }
        fputc('\n', f);
    }
    return ferror(f) ? tb_fail(TB_ERR_IO, "trajectory: write failed") : TB_OK;
}

tb_status tb_traj_save(const char *path, const tb_traj *tr)
{
    tb_outfile o;
    tb_status st = tb_out_open(&o, path);
    if (st) return st;
    st = tb_traj_write(o.f, tr);
    if (st) { tb_out_abort(&o); return st; }
    return tb_out_commit(&o);
}
