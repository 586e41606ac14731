// Streaming JSON writer.
#include "json.h"

#include <math.h>

void tb_json_init(tb_json *j, FILE *f, bool pretty)
{
    j->f = f;
    j->depth = 0;
    j->first[0] = true;
    j->pretty = pretty;
}

static void put_str(FILE *f, const char *s)
{
    fputc('"', f);
    for (const unsigned char *p = (const unsigned char *)(s ? s : ""); *p; p++) {
        switch (*p) {
        case '"': fputs("\\\"", f); break;
        case '\\': fputs("\\\\", f); break;
        case '\n': fputs("\\n", f); break;
        case '\r': fputs("\\r", f); break;
        case '\t': fputs("\\t", f); break;
        default:
            if (*p < 0x20) fprintf(f, "\\u%04x", *p);
            else fputc(*p, f);
        }
    }
    fputc('"', f);
}

static void indent(tb_json *j)
{
    if (!j->pretty) return;
    fputc('\n', j->f);
    for (int i = 0; i < j->depth; i++) fputs("  ", j->f);
}

static void sep(tb_json *j, const char *key)
{
    if (!j->first[j->depth]) fputc(',', j->f);
    j->first[j->depth] = false;
    if (j->depth > 0) indent(j);
    if (key) {
        put_str(j->f, key);
        fputs(j->pretty ? ": " : ":", j->f);
    }
}

static void open(tb_json *j, const char *key, char ch)
{
    sep(j, key);
    fputc(ch, j->f);
    if (j->depth + 1 < TB_JSON_MAX_DEPTH) j->depth++;
    j->first[j->depth] = true;
}

void tb_json_obj(tb_json *j, const char *key) { open(j, key, '{'); }
void tb_json_arr(tb_json *j, const char *key) { open(j, key, '['); }

void tb_json_end(tb_json *j, char close)
{
    bool empty = j->first[j->depth];
    if (j->depth > 0) j->depth--;
    if (!empty) indent(j);
    fputc(close, j->f);
}

void tb_json_num(tb_json *j, const char *key, double v)
{
    sep(j, key);
    if (isfinite(v)) fprintf(j->f, "%.10g", v);
    else fputs("null", j->f);
}

void tb_json_int(tb_json *j, const char *key, long v)
{
    sep(j, key);
    fprintf(j->f, "%ld", v);
}

void tb_json_bool(tb_json *j, const char *key, bool v)
{
    sep(j, key);
    fputs(v ? "true" : "false", j->f);
}

void tb_json_str(tb_json *j, const char *key, const char *s)
{
    sep(j, key);
    put_str(j->f, s);
}

void tb_json_null(tb_json *j, const char *key)
{
    sep(j, key);
    fputs("null", j->f);
}

void tb_json_finish(tb_json *j) { fputc('\n', j->f); }
