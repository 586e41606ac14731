// A small recursive-descent JSON reader (jsonv.h).
#include "jsonv.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef struct parser {
    const char *p, *start;
    char *err;
    size_t errcap;
    int failed;
} parser;

static int fail(parser *ps, const char *what)
{
    if (!ps->failed) {
        int line = 1;
        for (const char *q = ps->start; q < ps->p; q++) line += *q == '\n';
        snprintf(ps->err, ps->errcap, "line %d: %s", line, what);
    }
    ps->failed = 1;
    return -1;
}

static void skip_ws(parser *ps)
{
    while (*ps->p == ' ' || *ps->p == '\t' || *ps->p == '\n' || *ps->p == '\r') ps->p++;
}

static void put_utf8(char *out, size_t *n, unsigned cp)
{
    if (cp < 0x80) out[(*n)++] = (char)cp;
    else if (cp < 0x800) { out[(*n)++] = (char)(0xC0 | cp >> 6); out[(*n)++] = (char)(0x80 | (cp & 63)); }
    else {
        out[(*n)++] = (char)(0xE0 | cp >> 12);
        out[(*n)++] = (char)(0x80 | (cp >> 6 & 63));
        out[(*n)++] = (char)(0x80 | (cp & 63));
    }
}

static int parse_string(parser *ps, char **out)
{
    const char *q = ++ps->p; // after the opening quote
    size_t cap = 1;
    while (*q && *q != '"') { if (*q == '\\' && q[1]) q++; q++; cap += 3; }
    if (*q != '"') return fail(ps, "unterminated string");
    char *s = malloc(cap + 1);
    if (!s) return fail(ps, "out of memory");
    size_t n = 0;
    while (*ps->p != '"') {
        char c = *ps->p++;
        if (c != '\\') { s[n++] = c; continue; }
        c = *ps->p++;
        switch (c) {
        case 'n': s[n++] = '\n'; break;
        case 't': s[n++] = '\t'; break;
        case 'r': s[n++] = '\r'; break;
        case 'b': s[n++] = '\b'; break;
        case 'f': s[n++] = '\f'; break;
        case 'u': {
            unsigned cp = 0;
            for (int i = 0; i < 4; i++) {
                char h = *ps->p++;
                cp = cp * 16 + (unsigned)(h >= '0' && h <= '9' ? h - '0' : h >= 'a' && h <= 'f' ? h - 'a' + 10 : h >= 'A' && h <= 'F' ? h - 'A' + 10 : 0);
            }
            put_utf8(s, &n, cp);
            break;
        }
        default: s[n++] = c;
        }
    }
    ps->p++;
    s[n] = '\0';
    *out = s;
    return 0;
}

static int parse_value(parser *ps, tb_jv *v, int depth);

// Array or object: items separated by commas up to `close`.
static int parse_list(parser *ps, tb_jv *v, char close, int depth)
{
    int cap = 0;
    ps->p++;
    skip_ws(ps);
    if (*ps->p == close) { ps->p++; return 0; }
    for (;;) {
        if (v->n == cap) {
            cap = cap ? 2 * cap : 8;
            tb_jv *ni = realloc(v->items, (size_t)cap * sizeof *ni);
            char **nk = close == '}' ? realloc(v->keys, (size_t)cap * sizeof *nk) : v->keys;
            if (ni) v->items = ni;
            if (nk) v->keys = nk;
            if (!ni || (!nk && close == '}')) return fail(ps, "out of memory");
        }
        skip_ws(ps);
        if (close == '}') {
            if (*ps->p != '"') return fail(ps, "expected a key");
            if (parse_string(ps, &v->keys[v->n])) return -1;
            skip_ws(ps);
            if (*ps->p++ != ':') { free(v->keys[v->n]); return fail(ps, "expected ':'"); }
        }
        memset(&v->items[v->n], 0, sizeof v->items[0]);
        v->n++;
        if (parse_value(ps, &v->items[v->n - 1], depth + 1)) return -1;
        skip_ws(ps);
        if (*ps->p == ',') { ps->p++; continue; }
        if (*ps->p == close) { ps->p++; return 0; }
        return fail(ps, close == '}' ? "expected ',' or '}'" : "expected ',' or ']'");
    }
}

static int parse_value(parser *ps, tb_jv *v, int depth)
{
    if (depth > 64) return fail(ps, "nested too deeply");
    skip_ws(ps);
    char c = *ps->p;
    if (c == '{') { v->type = TB_JV_OBJ; return parse_list(ps, v, '}', depth); }
    if (c == '[') { v->type = TB_JV_ARR; return parse_list(ps, v, ']', depth); }
    if (c == '"') { v->type = TB_JV_STR; return parse_string(ps, &v->str); }
    if (strncmp(ps->p, "true", 4) == 0) { v->type = TB_JV_BOOL; v->b = true; ps->p += 4; return 0; }
    if (strncmp(ps->p, "false", 5) == 0) { v->type = TB_JV_BOOL; ps->p += 5; return 0; }
    if (strncmp(ps->p, "null", 4) == 0) { v->type = TB_JV_NULL; ps->p += 4; return 0; }
    char *e;
    double d = strtod(ps->p, &e);
    if (e == ps->p || !(c == '-' || (c >= '0' && c <= '9'))) return fail(ps, "expected a value");
    v->type = TB_JV_NUM;
    v->num = d;
    ps->p = e;
    return 0;
}

int tb_jv_parse(const char *text, tb_jv *out, char *err, size_t errcap)
{
    memset(out, 0, sizeof *out);
    parser ps = {text, text, err, errcap, 0};
    int rc = parse_value(&ps, out, 0);
    if (!rc) {
        skip_ws(&ps);
        if (*ps.p) rc = fail(&ps, "text after the end of the document");
    }
    if (rc) tb_jv_free(out);
    return rc;
}

void tb_jv_free(tb_jv *v)
{
    if (!v) return;
    for (int i = 0; i < v->n; i++) {
        tb_jv_free(&v->items[i]);
        if (v->keys) free(v->keys[i]);
    }
    free(v->items);
    free(v->keys);
    free(v->str);
    memset(v, 0, sizeof *v);
}

const tb_jv *tb_jv_get(const tb_jv *v, const char *key)
{
    if (!v || v->type != TB_JV_OBJ) return NULL;
    for (int i = 0; i < v->n; i++)
        if (strcmp(v->keys[i], key) == 0) return &v->items[i];
    return NULL;
}

double tb_jv_num(const tb_jv *v)
{
    return v && v->type == TB_JV_NUM ? v->num : NAN;
}

const char *tb_jv_str(const tb_jv *v)
{
    return v && v->type == TB_JV_STR ? v->str : NULL;
}

bool tb_jv_true(const tb_jv *v)
{
    return v && v->type == TB_JV_BOOL && v->b;
}
