// CSV reader: metadata, header, numeric fields with line numbers in errors.
#include "csv.h"

#include <ctype.h>
#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

char *tb_trim(char *s)
{
    while (*s && isspace((unsigned char)*s)) s++;
    char *e = s + strlen(s);
    while (e > s && isspace((unsigned char)e[-1])) *--e = '\0';
    return s;
}

// Length of a decimal number at s ([+-]digits[.digits][e[+-]digits], at
// least one mantissa digit), or 0. strtod() also takes hexadecimal ("0x10",
// "0x1p-3"), "inf", "infinity" and "nan(...)": none of them is a measured value.
static size_t decimal_len(const char *s)
{
    const char *p = s;
    int digits = 0;
    if (*p == '+' || *p == '-') p++;
    while (isdigit((unsigned char)*p)) { p++; digits++; }
    if (*p == '.') {
        p++;
        while (isdigit((unsigned char)*p)) { p++; digits++; }
    }
    if (!digits) return 0;
    if (*p == 'e' || *p == 'E') {
        const char *q = p + 1;
        if (*q == '+' || *q == '-') q++;
        if (!isdigit((unsigned char)*q)) return 0;
        while (isdigit((unsigned char)*q)) q++;
        p = q;
    }
    return (size_t)(p - s);
}

bool tb_parse_double(const char *s, double *out)
{
    while (*s && isspace((unsigned char)*s)) s++;
    if (*s == '\0') return false;
    if (strncasecmp(s, "nan", 3) == 0) {
        const char *e = s + 3;
        while (*e && isspace((unsigned char)*e)) e++;
        if (*e) return false;
        *out = NAN;
        return true;
    }
    size_t n = decimal_len(s);
    if (n == 0) return false;
    const char *e = s + n;
    while (*e && isspace((unsigned char)*e)) e++;
    if (*e) return false;
    char *end;
    errno = 0;
    double v = strtod(s, &end);
    if (end != s + n) return false; // (a locale with another decimal point)
    if (!isfinite(v)) return false; // overflow: never a measured value
    *out = v;
    return true;
}

const char *tb_number_note(const char *s)
{
    if (!s) return "";
    while (*s && isspace((unsigned char)*s)) s++;
    if (*s == '+' || *s == '-') s++;
    if (s[0] == '0' && (s[1] == 'x' || s[1] == 'X')) return " (hexadecimal is not accepted: write it in decimal)";
    if (strncasecmp(s, "inf", 3) == 0) return " (infinity is not a value)";
    return "";
}

FILE *tb_text_open(const char *path, tb_status *st)
{
    FILE *f = fopen(path, "rb");
    if (!f) { *st = tb_fail(TB_ERR_IO, "%s: cannot open: %s", path, strerror(errno)); return NULL; }
    struct stat sb;
    if (fstat(fileno(f), &sb) == 0 && S_ISDIR(sb.st_mode)) {
        fclose(f);
        *st = tb_fail(TB_ERR_INPUT, "%s: is a directory, not a file", path);
        return NULL;
    }
    // A UTF-8 byte order mark (as spreadsheet programs write) is not content.
    int b0 = fgetc(f), b1 = b0 == 0xEF ? fgetc(f) : EOF, b2 = b1 == 0xBB ? fgetc(f) : EOF;
    if (!(b0 == 0xEF && b1 == 0xBB && b2 == 0xBF)) rewind(f);
    *st = TB_OK;
    return f;
}

// Reads one line into c->buf (without the newline). Returns false at EOF.
static bool read_line(tb_csv *c, tb_status *st)
{
    *st = TB_OK;
    size_t len = 0;
    int ch;
    bool any = false;
    while ((ch = fgetc(c->f)) != EOF) {
        any = true;
        if (ch == '\n') break;
        if (ch == '\0') {
            *st = tb_fail(TB_ERR_INPUT, "%s:%d: NUL byte: not a text file", c->path, c->line + 1);
            return false;
        }
        if (len + 2 > c->bufcap) {
            size_t ncap = c->bufcap ? c->bufcap * 2 : 256;
            if (ncap > (size_t)1 << 24) {
                *st = tb_fail(TB_ERR_INPUT, "%s:%d: line longer than 16 MB", c->path, c->line + 1);
                return false;
            }
            char *nb = realloc(c->buf, ncap);
            if (!nb) { *st = tb_fail(TB_ERR_NOMEM, "%s: out of memory", c->path); return false; }
            c->buf = nb;
            c->bufcap = ncap;
        }
        c->buf[len++] = (char)ch;
    }
    if (ferror(c->f)) {
        *st = tb_fail(TB_ERR_IO, "%s:%d: read error: %s", c->path, c->line + 1, strerror(errno));
        return false;
    }
    if (!any) return false;
    if (!c->buf) { c->buf = malloc(1); c->bufcap = 1; if (!c->buf) { *st = TB_ERR_NOMEM; return false; } }
    if (len && c->buf[len - 1] == '\r') len--;
    c->buf[len] = '\0';
    // A UTF-8 byte order mark (spreadsheet exports) is not part of the first field.
    if (c->line == 0 && len >= 3 && memcmp(c->buf, "\xEF\xBB\xBF", 3) == 0) memmove(c->buf, c->buf + 3, len - 2);
    c->line++;
    return true;
}

// Splits c->buf into c->field[]. Supports double-quoted fields without
// embedded newlines.
static tb_status split(tb_csv *c)
{
    c->nfield = 0;
    char *p = c->buf;
    if (c->sep == 0) {
        char *save = NULL;
        for (char *tok = strtok_r(p, " \t", &save); tok; tok = strtok_r(NULL, " \t", &save)) {
            if (c->nfield == TB_CSV_MAX_COLS)
                return tb_fail(TB_ERR_INPUT, "%s:%d: more than %d fields", c->path, c->line, TB_CSV_MAX_COLS);
            c->field[c->nfield++] = tok;
        }
        return TB_OK;
    }
    for (;;) {
        if (c->nfield == TB_CSV_MAX_COLS)
            return tb_fail(TB_ERR_INPUT, "%s:%d: more than %d fields", c->path, c->line, TB_CSV_MAX_COLS);
        while (*p == ' ' || *p == '\t') p++;
        if (*p == '"') {
            char *start = ++p, *w = p;
            for (;;) {
                if (*p == '\0')
                    return tb_fail(TB_ERR_INPUT, "%s:%d: unterminated quoted field", c->path, c->line);
                if (*p == '"') {
                    if (p[1] == '"') { *w++ = '"'; p += 2; continue; }
                    p++;
                    break;
                }
                *w++ = *p++;
            }
            while (*p == ' ' || *p == '\t') p++;
            if (*p != ',' && *p != '\0')
                return tb_fail(TB_ERR_INPUT, "%s:%d: text after a quoted field", c->path, c->line);
            char sepch = *p;
            *w = '\0';
            c->field[c->nfield++] = start;
            if (sepch == '\0') break;
            p++;
            continue;
        }
        char *start = p;
        while (*p && *p != ',') p++;
        char sepch = *p;
        *p = '\0';
        c->field[c->nfield++] = tb_trim(start);
        if (sepch == '\0') break;
        p++;
    }
    return TB_OK;
}

static tb_status open_file(tb_csv *c, const char *path)
{
    memset(c, 0, sizeof *c);
    c->path = path;
    c->sep = ',';
    tb_status st;
    c->f = tb_text_open(path, &st);
    return st;
}

tb_status tb_csv_open(tb_csv *c, const char *path)
{
    tb_status st = open_file(c, path);
    if (st) return st;
    for (;;) {
        if (!read_line(c, &st)) {
            if (st == TB_OK) st = tb_fail(TB_ERR_INPUT, "%s:%d: no header line (empty file?)", path, c->line + 1);
            goto fail;
        }
        char *s = tb_trim(c->buf);
        if (*s == '\0') continue;
        if (*s == '#') {
            char *kv = tb_trim(s + 1);
            char *colon = strchr(kv, ':');
            if (colon && c->nmeta < TB_CSV_MAX_META) {
                *colon = '\0';
                c->meta_key[c->nmeta] = strdup(tb_trim(kv));
                c->meta_val[c->nmeta] = strdup(tb_trim(colon + 1));
                if (!c->meta_key[c->nmeta] || !c->meta_val[c->nmeta]) { st = TB_ERR_NOMEM; goto fail; }
                c->nmeta++;
            }
            continue;
        }
        memmove(c->buf, s, strlen(s) + 1);
        break;
    }
    if ((st = split(c))) goto fail;
    c->ncol = c->nfield;
    for (int i = 0; i < c->ncol; i++) {
        if (c->field[i][0] == '\0') {
            st = tb_fail(TB_ERR_INPUT, "%s:%d: header column %d is empty", path, c->line, i + 1);
            goto fail;
        }
        for (int j = 0; j < i; j++)
            if (strcmp(c->names[j], c->field[i]) == 0) {
                st = tb_fail(TB_ERR_INPUT, "%s:%d: duplicate column '%s'", path, c->line, c->field[i]);
                goto fail;
            }
        c->names[i] = strdup(c->field[i]);
        if (!c->names[i]) { st = TB_ERR_NOMEM; goto fail; }
    }
    return TB_OK;
fail:
    tb_csv_close(c);
    return st;
}

tb_status tb_csv_open_ws(tb_csv *c, const char *path, int ncol)
{
    tb_status st = open_file(c, path);
    if (st) return st;
    c->sep = 0;
    c->ncol = ncol;
    return TB_OK;
}

void tb_csv_close(tb_csv *c)
{
    if (!c) return;
    if (c->f) fclose(c->f);
    free(c->buf);
    for (int i = 0; i < c->ncol && c->sep; i++) free(c->names[i]);
    for (int i = 0; i < c->nmeta; i++) { free(c->meta_key[i]); free(c->meta_val[i]); }
    memset(c, 0, sizeof *c);
}

int tb_csv_col(const tb_csv *c, const char *name)
{
    for (int i = 0; i < c->ncol; i++)
        if (c->names[i] && strcmp(c->names[i], name) == 0) return i;
    return -1;
}

tb_status tb_csv_next(tb_csv *c, bool *eof)
{
    tb_status st;
    *eof = false;
    for (;;) {
        if (!read_line(c, &st)) {
            if (st == TB_OK) *eof = true;
            return st;
        }
        char *s = tb_trim(c->buf);
        if (*s == '\0' || *s == '#') continue;
        memmove(c->buf, s, strlen(s) + 1);
        break;
    }
    if ((st = split(c))) return st;
    if (c->nfield != c->ncol)
        return tb_fail(TB_ERR_INPUT, "%s:%d: %d fields, expected %d", c->path, c->line, c->nfield, c->ncol);
    return TB_OK;
}

tb_status tb_csv_num(const tb_csv *c, int col, bool allow_missing, double *out)
{
    const char *s = c->field[col];
    const char *name = c->sep ? c->names[col] : NULL;
    char colname[32];
    if (!name) { snprintf(colname, sizeof colname, "column %d", col + 1); name = colname; }
    if (s[0] == '\0') {
        if (!allow_missing) return tb_fail(TB_ERR_INPUT, "%s:%d: %s is empty", c->path, c->line, name);
        *out = NAN;
        return TB_OK;
    }
    if (!tb_parse_double(s, out))
        return tb_fail(TB_ERR_INPUT, "%s:%d: %s is not a finite number: '%.40s'%s", c->path, c->line, name, s,
                       tb_number_note(s));
    if (isnan(*out) && !allow_missing)
        return tb_fail(TB_ERR_INPUT, "%s:%d: %s is NaN", c->path, c->line, name);
    return TB_OK;
}

const char *tb_csv_str(const tb_csv *c, int col)
{
    return (col >= 0 && col < c->nfield) ? c->field[col] : "";
}

const char *tb_csv_meta(const tb_csv *c, const char *key)
{
    for (int i = 0; i < c->nmeta; i++)
        if (strcmp(c->meta_key[i], key) == 0) return c->meta_val[i];
    return NULL;
}
