// Trial manifest and measured summary readers (docs/formats.md).
#include "tailbeat/campaign.h"

#include <errno.h>
#include <math.h>
#include <stdarg.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "csv.h"
#include "outfile.h"
#include "tailbeat/model.h"

// The last four are a Planned trials CSV's (tailbeat design), informative
// here: a plan with `source` added is the manifest of its recorded trials.
static const char *const MANIFEST_COLS[] = {"trial", "bias_deg", "amp_deg", "freq_hz", "source",
                                            "phase_deg", "t_start", "calib", "group", "kind", "start",
                                            "record_from_s", "duration_s", "reason", "power"};
#define NCOLS ((int)(sizeof MANIFEST_COLS / sizeof MANIFEST_COLS[0]))

static tb_status add_error(tb_manifest *m, const char *fmt, ...)
{
    char buf[1024];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    char **e = realloc(m->errors, (size_t)(m->nerr + 1) * sizeof *e);
    if (!e) return tb_fail(TB_ERR_NOMEM, "manifest: out of memory");
    m->errors = e;
    if (!(e[m->nerr] = strdup(buf))) return tb_fail(TB_ERR_NOMEM, "manifest: out of memory");
    m->nerr++;
    return TB_OK;
}

// False when the resolved path does not fit in dst (never silently cut).
static bool resolve(char *dst, size_t cap, const char *dir, const char *rel)
{
    int n;
    if (rel[0] == '/' || !dir[0]) n = snprintf(dst, cap, "%s", rel);
    else n = snprintf(dst, cap, "%s/%s", dir, rel);
    return n >= 0 && (size_t)n < cap;
}

// Why a path from the manifest cannot be used as an input file, or NULL.
static const char *not_a_file(const char *path)
{
    struct stat sb;
    if (stat(path, &sb) != 0) return "not found";
    if (S_ISDIR(sb.st_mode)) return "is a directory, not a file";
    if (!S_ISREG(sb.st_mode)) return "is not a regular file";
    return NULL;
}

static bool ends_with(const char *s, const char *suffix)
{
    size_t n = strlen(s), k = strlen(suffix);
    return n >= k && strcasecmp(s + n - k, suffix) == 0;
}

// Why a trajectory CSV cannot take a calibration, or NULL: it must have the
// image positions px, py and no pool x, y of its own (a calibration would
// replace them: which one is meant?). Only the header and the x, y fields are
// looked at; a file that cannot be read is left to the trial's own read.
static const char *calib_conflict(const char *src, char *buf, size_t cap)
{
    tb_csv c;
    if (tb_csv_open(&c, src)) { tb_clear_error(); return NULL; }
    const char *why = NULL;
    int cx = tb_csv_col(&c, "x"), cy = tb_csv_col(&c, "y");
    if (tb_csv_col(&c, "px") < 0 || tb_csv_col(&c, "py") < 0) why = "has no px, py columns: nothing to calibrate";
    bool eof = false;
    while (!why && cx >= 0 && cy >= 0 && tb_csv_next(&c, &eof) == TB_OK && !eof) {
        double x, y;
        if (tb_csv_num(&c, cx, true, &x) || tb_csv_num(&c, cy, true, &y)) break;
        if (isfinite(x) && isfinite(y)) {
            snprintf(buf, cap, "already has pool x, y (line %d): ambiguous; give either the calibration or x, y", c.line);
            why = buf;
        }
    }
    tb_csv_close(&c);
    tb_clear_error();
    return why;
}

void tb_manifest_free(tb_manifest *m)
{
    if (!m) return;
    free(m->trials);
    for (int i = 0; i < m->nerr; i++) free(m->errors[i]);
    free(m->errors);
    memset(m, 0, sizeof *m);
}

// Formats why a row is skipped into buf; returns buf.
static const char *skipped(char *buf, size_t cap, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 3, 4)))
#endif
    ;
static const char *skipped(char *buf, size_t cap, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(buf, cap, fmt, ap);
    va_end(ap);
    return buf;
}

// The manifest's columns: every one known, the first five present; col[k]
// the index of MANIFEST_COLS[k] (-1: absent).
static tb_status manifest_columns(const tb_csv *c, const char *path, int *col)
{
    for (int i = 0; i < c->ncol; i++) {
        bool known = false;
        for (size_t k = 0; k < sizeof MANIFEST_COLS / sizeof MANIFEST_COLS[0]; k++)
            if (strcmp(c->names[i], MANIFEST_COLS[k]) == 0) known = true;
        if (!known)
            return tb_fail(TB_ERR_INPUT, "%s:%d: unknown column '%s' (known: trial, bias_deg, amp_deg, freq_hz, source, "
                                         "phase_deg, t_start, calib, group, kind, start, and a plan's record_from_s, duration_s, reason, "
                                         "power)", path, c->line, c->names[i]);
    }
    for (int k = 0; k < NCOLS; k++) col[k] = tb_csv_col(c, MANIFEST_COLS[k]);
    for (int k = 0; k < 5; k++)
        if (col[k] < 0) return tb_fail(TB_ERR_INPUT, "%s:%d: required column '%s' missing", path, c->line, MANIFEST_COLS[k]);
    return TB_OK;
}

// The row's optional calibration (resolved against dir, and only for a
// video or a trajectory without pool positions). Returns why the row is
// skipped (in buf), or NULL.
static const char *row_calib(const tb_csv *c, const int *col, const char *dir, const char *path, tb_trial *t, char *buf, size_t cap)
{
    if (col[7] < 0 || !tb_csv_str(c, col[7])[0]) return NULL;
    const char *why = resolve(t->calib, sizeof t->calib, dir, tb_csv_str(c, col[7])) ? not_a_file(t->calib) : "path too long";
    if (why) return skipped(buf, cap, "%s:%d: trial '%s' skipped: calib '%.300s' %s", path, c->line, t->id, t->calib, why);
    char conflict[200];
    if (!t->is_video && (why = calib_conflict(t->source, conflict, sizeof conflict)))
        return skipped(buf, cap, "%s:%d: trial '%s' skipped: calib '%.300s' given for the trajectory CSV '%.300s', which %s",
                       path, c->line, t->id, t->calib, t->source, why);
    return NULL;
}

// One row as a trial. Returns why the row is skipped (in buf), or NULL.
static const char *row_trial(const tb_csv *c, const int *col, const char *dir, const char *path, tb_trial *t, char *buf, size_t cap)
{
    memset(t, 0, sizeof *t);
    t->line = c->line;
    const char *id = tb_csv_str(c, col[0]);
    if (!id[0]) return skipped(buf, cap, "%s:%d: empty trial id", path, c->line);
    if (strlen(id) >= sizeof t->id)
        return skipped(buf, cap, "%s:%d: trial '%.40s...' skipped: id longer than %zu characters", path, c->line, id,
                        sizeof t->id - 1);
    snprintf(t->id, sizeof t->id, "%s", id);
    const char *what = NULL;
    double *dst[] = {&t->bias_deg, &t->amp_deg, &t->freq_hz};
    for (int k = 1; k <= 3 && !what; k++)
        if (tb_csv_num(c, col[k], false, dst[k - 1])) what = tb_last_error();
    t->phase_deg = 0;
    t->t_start_s = 0;
    if (!what && col[5] >= 0 && tb_csv_num(c, col[5], true, &t->phase_deg)) what = tb_last_error();
    if (!what && col[6] >= 0 && tb_csv_num(c, col[6], true, &t->t_start_s)) what = tb_last_error();
    t->phase_given = !isnan(t->phase_deg) && col[5] >= 0;
    if (isnan(t->phase_deg)) t->phase_deg = 0;
    if (isnan(t->t_start_s)) t->t_start_s = 0;
    if (what) return skipped(buf, cap, "%s (trial '%s' skipped)", what, t->id);
    tb_pattern p = tb_pattern_deg(t->bias_deg, t->amp_deg, t->freq_hz);
    if (tb_pattern_validate(&p)) return skipped(buf, cap, "%s:%d: trial '%s' skipped: %s", path, c->line, t->id, tb_last_error());
    const char *src = tb_csv_str(c, col[4]);
    if (!src[0]) return skipped(buf, cap, "%s:%d: trial '%s' skipped: empty source", path, c->line, t->id);
    const char *why = resolve(t->source, sizeof t->source, dir, src) ? not_a_file(t->source) : "path too long";
    if (why)
        return skipped(buf, cap, "%s:%d: trial '%s' skipped: source '%.300s' %s", path, c->line, t->id, t->source, why);
    t->is_video = !ends_with(t->source, ".csv");
    if ((why = row_calib(c, col, dir, path, t, buf, cap))) return why;
    if (col[8] >= 0 && tb_csv_str(c, col[8])[0]) {
        const char *g = tb_csv_str(c, col[8]);
        if (strlen(g) >= sizeof t->group)
            return skipped(buf, cap, "%s:%d: trial '%s' skipped: group longer than %zu characters", path, c->line, t->id,
                            sizeof t->group - 1);
        snprintf(t->group, sizeof t->group, "%s", g);
    } else snprintf(t->group, sizeof t->group, "b%g_a%g_f%g", t->bias_deg, t->amp_deg, t->freq_hz);
    t->kind = t->bias_deg == 0 ? TB_TRIAL_FORWARD : TB_TRIAL_TURN;
    if (col[9] >= 0 && tb_csv_str(c, col[9])[0]) {
        const char *k = tb_csv_str(c, col[9]);
        if (strcmp(k, "turn") == 0) t->kind = TB_TRIAL_TURN;
        else if (strcmp(k, "forward") == 0) t->kind = TB_TRIAL_FORWARD;
        else return skipped(buf, cap, "%s:%d: trial '%s' skipped: kind must be 'turn' or 'forward', got '%s'", path, c->line, t->id, k);
    }
    t->start = TB_START_UNKNOWN;
    if (col[10] >= 0 && tb_csv_str(c, col[10])[0]) {
        const char *k = tb_csv_str(c, col[10]);
        if (strcmp(k, "rest") == 0) t->start = TB_START_REST;
        else if (strcmp(k, "moving") == 0) t->start = TB_START_MOVING;
        else return skipped(buf, cap, "%s:%d: trial '%s' skipped: start must be 'rest' or 'moving' (or empty: decided from "
                            "the data), got '%s'", path, c->line, t->id, k);
    }
    return NULL;
}

// A trial clashing with one already read: the same id, or the same group
// with another pattern. Returns why the row is skipped (in buf), or NULL.
static const char *row_clash(const tb_manifest *out, const tb_trial *t, const char *path, char *buf, size_t cap)
{
    for (size_t i = 0; i < out->n; i++)
        if (strcmp(out->trials[i].id, t->id) == 0)
            return skipped(buf, cap, "%s:%d: trial '%s' skipped: duplicate id (first on line %d)", path, t->line, t->id,
                            out->trials[i].line);
    // A group is repetitions of one pattern: its trials must agree on it,
    // or the summary would average different patterns under the first one's.
    for (size_t i = 0; i < out->n; i++) {
        const tb_trial *g = &out->trials[i];
        if (strcmp(g->group, t->group) != 0) continue;
        if (g->bias_deg != t->bias_deg || g->amp_deg != t->amp_deg || g->freq_hz != t->freq_hz || g->kind != t->kind)
            return skipped(buf, cap, "%s:%d: trial '%s' skipped: group '%s' is bias %g, amp %g deg, %g Hz, %s (trial '%s', line %d), "
                            "this trial is bias %g, amp %g deg, %g Hz, %s", path, t->line, t->id, t->group, g->bias_deg,
                            g->amp_deg, g->freq_hz, g->kind == TB_TRIAL_FORWARD ? "forward" : "turn", g->id, g->line,
                            t->bias_deg, t->amp_deg, t->freq_hz, t->kind == TB_TRIAL_FORWARD ? "forward" : "turn");
    }
    return NULL;
}

tb_status tb_manifest_read(const char *path, tb_manifest *out)
{
    memset(out, 0, sizeof *out);
    snprintf(out->path, sizeof out->path, "%s", path);
    tb_csv c;
    tb_status st = tb_csv_open(&c, path);
    if (st) return st;
    const char *robot = tb_csv_meta(&c, "robot");
    out->robot_unknown = robot && strncmp(robot, "unknown", 7) == 0;
    int col[NCOLS];
    if ((st = manifest_columns(&c, path, col))) { tb_csv_close(&c); return st; }
    char dir[4096];
    snprintf(dir, sizeof dir, "%s", path);
    char *slash = strrchr(dir, '/');
    if (slash) *slash = '\0';
    else dir[0] = '\0';
    size_t cap = 0;
    bool eof = false;
    while (st == TB_OK) {
        st = tb_csv_next(&c, &eof);
        if (st == TB_ERR_INPUT) { // a malformed row is skipped with its reason
            st = add_error(out, "%s", tb_last_error());
            continue;
        }
        if (st || eof) break;
        tb_trial t;
        char buf[2400];
        const char *skip = row_trial(&c, col, dir, path, &t, buf, sizeof buf);
        if (!skip) skip = row_clash(out, &t, path, buf, sizeof buf);
        if (skip) { st = add_error(out, "%s", skip); continue; }
        if (out->n == cap) {
            size_t ncap = cap ? 2 * cap : 16;
            tb_trial *nt = realloc(out->trials, ncap * sizeof *nt);
            if (!nt) { st = tb_fail(TB_ERR_NOMEM, "manifest: out of memory"); break; }
            out->trials = nt;
            cap = ncap;
        }
        out->trials[out->n++] = t;
    }
    tb_csv_close(&c);
    if (st) tb_manifest_free(out);
    return st;
}

void tb_summary_free(tb_summary *s)
{
    if (!s) return;
    free(s->rows);
    memset(s, 0, sizeof *s);
}

tb_status tb_summary_read(const char *path, tb_summary *out) { return tb_summary_read_ex(path, false, out); }

tb_status tb_summary_read_ex(const char *path, bool allow_empty, tb_summary *out)
{
    memset(out, 0, sizeof *out);
    tb_csv c;
    tb_status st = tb_csv_open(&c, path);
    if (st) return st;
    static const char *const req[] = {"bias_deg", "amp_deg", "freq_hz", "n", "radius_m", "radius_sd_m", "period_s", "period_sd_s"};
    int col[8];
    for (int k = 0; k < 8; k++)
        if ((col[k] = tb_csv_col(&c, req[k])) < 0) {
            st = tb_fail(TB_ERR_INPUT, "%s:%d: required column '%s' missing", path, c.line, req[k]);
            tb_csv_close(&c);
            return st;
        }
    int cs = tb_csv_col(&c, "speed_mps"), cb = tb_csv_col(&c, "beta0_rad"), cg = tb_csv_col(&c, "group");
    int cre = tb_csv_col(&c, "radius_se_m"), cpe = tb_csv_col(&c, "period_se_s");
    size_t cap = 0;
    bool eof = false;
    while (st == TB_OK) {
        if ((st = tb_csv_next(&c, &eof)) || eof) break;
        tb_summary_row r;
        memset(&r, 0, sizeof r);
        double n = 0;
        double *dst[8] = {&r.bias_deg, &r.amp_deg, &r.freq_hz, &n, &r.radius_m, &r.radius_sd_m, &r.period_s, &r.period_sd_s};
        for (int k = 0; k < 8 && st == TB_OK; k++) st = tb_csv_num(&c, col[k], k >= 4, dst[k]);
        r.speed_mps = r.beta0_rad = NAN;
        if (st == TB_OK && cs >= 0) st = tb_csv_num(&c, cs, true, &r.speed_mps);
        if (st == TB_OK && cb >= 0) st = tb_csv_num(&c, cb, true, &r.beta0_rad);
        r.radius_se_m = r.period_se_s = NAN;
        if (st == TB_OK && cre >= 0) st = tb_csv_num(&c, cre, true, &r.radius_se_m);
        if (st == TB_OK && cpe >= 0) st = tb_csv_num(&c, cpe, true, &r.period_se_s);
        if (st == TB_OK && ((isfinite(r.radius_se_m) && r.radius_se_m < 0) || (isfinite(r.period_se_s) && r.period_se_s < 0))) {
            st = tb_fail(TB_ERR_INPUT, "%s:%d: radius_se_m and period_se_s must be >= 0", path, c.line);
            break;
        }
        if (st) break;
        if (n < 1 || n != floor(n) || n > 1e6) { st = tb_fail(TB_ERR_INPUT, "%s:%d: n must be a whole number >= 1, got %g", path, c.line, n); break; }
        r.n = (int)n;
        tb_pattern p = tb_pattern_deg(r.bias_deg, r.amp_deg, r.freq_hz);
        if (tb_pattern_validate(&p)) { st = tb_fail(TB_ERR_INPUT, "%s:%d: %s", path, c.line, tb_last_error()); break; }
        if ((isfinite(r.radius_m) && !(r.radius_m > 0)) || (isfinite(r.period_s) && !(r.period_s > 0)) ||
            (isfinite(r.radius_sd_m) && r.radius_sd_m < 0) || (isfinite(r.period_sd_s) && r.period_sd_s < 0)) {
            st = tb_fail(TB_ERR_INPUT, "%s:%d: radius and period must be > 0 and their sd >= 0", path, c.line);
            break;
        }
        if (cg >= 0) snprintf(r.group, sizeof r.group, "%s", tb_csv_str(&c, cg));
        // One row per pattern (and group): a repeated one would count twice in
        // every comparison and fit.
        for (size_t i = 0; i < out->n && st == TB_OK; i++) {
            const tb_summary_row *q = &out->rows[i];
            if (q->bias_deg == r.bias_deg && q->amp_deg == r.amp_deg && q->freq_hz == r.freq_hz && strcmp(q->group, r.group) == 0)
                st = tb_fail(TB_ERR_INPUT, "%s:%d: pattern bias %g, amp %g deg, %g Hz%s%s%s appears twice (row %zu before): "
                             "merge the rows or give them different groups", path, c.line, r.bias_deg, r.amp_deg, r.freq_hz,
                             r.group[0] ? " (group '" : "", r.group, r.group[0] ? "')" : "", i + 1);
        }
        if (st) break;
        if (out->n == cap) {
            size_t ncap = cap ? 2 * cap : 16;
            tb_summary_row *nr = realloc(out->rows, ncap * sizeof *nr);
            if (!nr) { st = tb_fail(TB_ERR_NOMEM, "summary: out of memory"); break; }
            out->rows = nr;
            cap = ncap;
        }
        out->rows[out->n++] = r;
    }
    tb_csv_close(&c);
    if (st == TB_OK && out->n == 0 && !allow_empty) st = tb_fail(TB_ERR_INPUT, "%s: no data rows", path);
    if (st) tb_summary_free(out);
    return st;
}

static void num(FILE *f, double v, const char *sep)
{
    if (isfinite(v)) fprintf(f, "%.8g", v);
    fputs(sep, f);
}

void tb_summary_write(FILE *f, const tb_summary *s)
{
    // the SE columns only when some row has one (summaries built by hand stay as they were)
    bool se = false;
    for (size_t i = 0; i < s->n; i++) se |= s->rows[i].radius_se_m > 0 || s->rows[i].period_se_s > 0;
    fprintf(f, "bias_deg,amp_deg,freq_hz,n,radius_m,radius_sd_m,period_s,period_sd_s,speed_mps,beta0_rad,group%s\n",
            se ? ",radius_se_m,period_se_s" : "");
    for (size_t i = 0; i < s->n; i++) {
        const tb_summary_row *r = &s->rows[i];
        num(f, r->bias_deg, ",");
        num(f, r->amp_deg, ",");
        num(f, r->freq_hz, ",");
        fprintf(f, "%d,", r->n);
        num(f, r->radius_m, ",");
        num(f, r->radius_sd_m, ",");
        num(f, r->period_s, ",");
        num(f, r->period_sd_s, ",");
        num(f, r->speed_mps, ",");
        num(f, r->beta0_rad, ",");
        fprintf(f, "%s", r->group);
        if (se) {
            fputc(',', f);
            num(f, r->radius_se_m > 0 ? r->radius_se_m : NAN, ",");
            num(f, r->period_se_s > 0 ? r->period_se_s : NAN, "");
        }
        fputc('\n', f);
    }
}

tb_status tb_summary_save(const char *path, const tb_summary *s)
{
    tb_outfile o;
    tb_status st = tb_out_open(&o, path);
    if (st) return st;
    tb_summary_write(o.f, s);
    return tb_out_commit(&o);
}
