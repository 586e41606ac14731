// The report's shared pieces (report_int.h): HTML escapes, inlined SVGs and
// plots, the trials table's cells, discovery's per-trial numbers. The section
// writers (report_disc.c, report_tables.c) and the page (report.c) build on
// these; nothing here calls back up.
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "csv.h"
#include "plot.h"
#include "report_int.h"
#include "tailbeat/fmt.h"

void rp_esc(FILE *f, const char *s)
{
    for (; s && *s; s++) {
        switch (*s) {
        case '<': fputs("&lt;", f); break;
        case '>': fputs("&gt;", f); break;
        case '&': fputs("&amp;", f); break;
        case '"': fputs("&quot;", f); break;
        default: fputc(*s, f);
        }
    }
}

char *rp_slurp(const char *path, size_t *len)
{
    FILE *f = fopen(path, "rb");
    if (!f) return NULL;
    size_t cap = 1 << 16, n = 0;
    char *buf = malloc(cap + 1);
    while (buf) {
        size_t k = fread(buf + n, 1, cap - n, f);
        n += k;
        if (n < cap) break;
        char *nb = realloc(buf, 2 * cap + 1);
        if (!nb) { free(buf); buf = NULL; break; }
        buf = nb;
        cap *= 2;
    }
    fclose(f);
    if (buf) buf[n] = '\0';
    if (len) *len = n;
    return buf;
}

// Every plot names its clip path from its content; two equal plots in one
// page would share it, so each inlined SVG gets a counter prefix.
void rp_inline_svg(rp_page *pg, const char *text)
{
    char pre[32];
    snprintf(pre, sizeof pre, "s%d_", ++pg->svg_count);
    for (const char *p = text; *p;) {
        if (strncmp(p, "id=\"", 4) == 0) { fputs("id=\"", pg->f); fputs(pre, pg->f); p += 4; continue; }
        if (strncmp(p, "url(#", 5) == 0) { fputs("url(#", pg->f); fputs(pre, pg->f); p += 5; continue; }
        if (strncmp(p, "<?xml", 5) == 0) { const char *e = strstr(p, "?>"); p = e ? e + 2 : p + 5; continue; }
        fputc(*p++, pg->f);
    }
}

bool rp_inline_svg_file(rp_page *pg, const char *path, const char *cls)
{
    char *t = rp_slurp(path, NULL);
    if (!t) return false;
    fprintf(pg->f, "<figure class=\"%s\">", cls ? cls : "fig");
    rp_inline_svg(pg, t);
    fputs("</figure>\n", pg->f);
    free(t);
    return true;
}

void rp_inline_plot(rp_page *pg, const tb_plot *p, const char *cls)
{
    char *buf = NULL;
    size_t len = 0;
    FILE *ms = open_memstream(&buf, &len);
    if (!ms) return;
    tb_plot_write(p, ms);
    fclose(ms);
    if (cls) fprintf(pg->f, "<figure class=\"%s\">", cls);
    else fputs("<figure>", pg->f);
    rp_inline_svg(pg, buf);
    fputs("</figure>\n", pg->f);
    free(buf);
}

const char *rp_cell(const rp_page *pg, int i, int col)
{
    const char *s = pg->tr.cell[(size_t)i * RT_NCOL + col];
    return s ? s : "";
}

double rp_cell_num(const rp_page *pg, int i, int col)
{
    double v;
    const char *s = rp_cell(pg, i, col);
    return s[0] && tb_parse_double(s, &v) ? v : NAN;
}

const char *rp_setting(char *buf, size_t cap, double v)
{
    if (!isfinite(v)) return tb_fmt_value(buf, cap, v, 3, NULL);
    snprintf(buf, cap, "%.4g", v); // settings are exact inputs, not measurements
    return buf;
}

const char *rp_speed(char *buf, size_t cap, double v_mps)
{
    tb_fmt_length(buf, cap, v_mps, NAN);
    if (isfinite(v_mps)) strncat(buf, "/s", cap - strlen(buf) - 1);
    return buf;
}

void rp_td_num(FILE *f, double sortkey, const char *text)
{
    if (isfinite(sortkey)) fprintf(f, "<td data-v=\"%.9g\">", sortkey);
    else fputs("<td data-v=\"\">", f);
    rp_esc(f, text);
    fputs("</td>", f);
}

double rp_disc_trial_num(const rp_page *pg, const char *trial, const char *key)
{
    const tb_jv *t = tb_jv_get(&pg->disc, "trials");
    for (int k = 0; t && t->type == TB_JV_ARR && k < t->n; k++) {
        const char *id = tb_jv_str(tb_jv_get(&t->items[k], "trial"));
        if (id && strcmp(id, trial) == 0) return tb_jv_num(tb_jv_get(&t->items[k], key));
    }
    return NAN;
}

