// SVG plots: axes with "nice" ticks, series, legend.
#include "plot.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "outfile.h"

tb_plot tb_plot_default(void)
{
    tb_plot p;
    memset(&p, 0, sizeof p);
    p.width = 640;
    p.height = 420;
    return p;
}

int tb_plot_add(tb_plot *p, tb_plot_kind kind, const double *x, const double *y, size_t n,
                const char *label, const char *color)
{
    if (p->nseries == TB_PLOT_MAX_SERIES) return -1;
    tb_plot_series *s = &p->s[p->nseries];
    memset(s, 0, sizeof *s);
    s->kind = kind;
    s->x = x;
    s->y = y;
    s->n = n;
    s->label = label;
    s->color = color ? color : "#1f77b4";
    return p->nseries++;
}

static double nice_step(double span, int target)
{
    if (!(span > 0)) return 1;
    double raw = span / target, mag = pow(10, floor(log10(raw))), f = raw / mag;
    double nf = f < 1.5 ? 1 : f < 3 ? 2 : f < 7 ? 5 : 10;
    return nf * mag;
}

static void esc(FILE *f, const char *s)
{
    for (; s && *s; s++) {
        if (*s == '<') fputs("&lt;", f);
        else if (*s == '>') fputs("&gt;", f);
        else if (*s == '&') fputs("&amp;", f);
        else fputc(*s, f);
    }
}

void tb_plot_write(const tb_plot *p, FILE *f)
{
    double x0 = INFINITY, x1 = -INFINITY, y0 = INFINITY, y1 = -INFINITY;
    for (int k = 0; k < p->nseries; k++) {
        const tb_plot_series *s = &p->s[k];
        for (size_t i = 0; i < s->n; i++) {
            double e = (s->kind == TB_PLOT_ERRBAR && s->yerr && isfinite(s->yerr[i])) ? s->yerr[i] : 0;
            if (!isfinite(s->x[i]) || !isfinite(s->y[i])) continue;
            if (s->x[i] < x0) x0 = s->x[i];
            if (s->x[i] > x1) x1 = s->x[i];
            if (s->y[i] - e < y0) y0 = s->y[i] - e;
            if (s->y[i] + e > y1) y1 = s->y[i] + e;
        }
    }
    if (!isfinite(x0)) { x0 = 0; x1 = 1; y0 = 0; y1 = 1; }
    if (x1 - x0 < 1e-12) { x0 -= 0.5; x1 += 0.5; }
    if (y1 - y0 < 1e-12) { double m = fabs(y0) > 0 ? fabs(y0) * 0.1 : 0.5; y0 -= m; y1 += m; }
    double padx = 0.04 * (x1 - x0), pady = 0.06 * (y1 - y0);
    x0 -= padx; x1 += padx; y0 -= pady; y1 += pady;
    const double L = 70, R = 20, T = p->title ? 34 : 14, B = 50;
    double W = p->width - L - R, H = p->height - T - B;
    if (p->equal_aspect) {
        double sx = W / (x1 - x0), sy = H / (y1 - y0), sc = sx < sy ? sx : sy;
        double cx = 0.5 * (x0 + x1), cy = 0.5 * (y0 + y1);
        x0 = cx - 0.5 * W / sc; x1 = cx + 0.5 * W / sc;
        y0 = cy - 0.5 * H / sc; y1 = cy + 0.5 * H / sc;
    }
#define PX(v) (L + ((v) - x0) / (x1 - x0) * W)
#define PY(v) (T + H - ((v) - y0) / (y1 - y0) * H)
    fprintf(f, "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"%d\" height=\"%d\" viewBox=\"0 0 %d %d\" "
               "font-family=\"sans-serif\" font-size=\"12\">\n", p->width, p->height, p->width, p->height);
    fprintf(f, "<rect width=\"100%%\" height=\"100%%\" fill=\"white\"/>\n");
    if (p->title) { fprintf(f, "<text x=\"%g\" y=\"20\" text-anchor=\"middle\" font-size=\"14\">", L + W / 2); esc(f, p->title); fputs("</text>\n", f); }
    fprintf(f, "<rect x=\"%g\" y=\"%g\" width=\"%g\" height=\"%g\" fill=\"none\" stroke=\"#444\"/>\n", L, T, W, H);
    double st = nice_step(x1 - x0, 6);
    for (double v = ceil(x0 / st) * st; v <= x1 + 1e-9 * st; v += st) {
        double vv = fabs(v) < 1e-12 * st ? 0 : v;
        fprintf(f, "<line x1=\"%.1f\" y1=\"%.1f\" x2=\"%.1f\" y2=\"%.1f\" stroke=\"#ddd\"/>", PX(vv), T, PX(vv), T + H);
        fprintf(f, "<text x=\"%.1f\" y=\"%.1f\" text-anchor=\"middle\">%g</text>\n", PX(vv), T + H + 16, vv);
    }
    st = nice_step(y1 - y0, 6);
    for (double v = ceil(y0 / st) * st; v <= y1 + 1e-9 * st; v += st) {
        double vv = fabs(v) < 1e-12 * st ? 0 : v;
        fprintf(f, "<line x1=\"%.1f\" y1=\"%.1f\" x2=\"%.1f\" y2=\"%.1f\" stroke=\"#ddd\"/>", L, PY(vv), L + W, PY(vv));
        fprintf(f, "<text x=\"%.1f\" y=\"%.1f\" text-anchor=\"end\">%g</text>\n", L - 6, PY(vv) + 4, vv);
    }
    if (p->xlabel) { fprintf(f, "<text x=\"%g\" y=\"%d\" text-anchor=\"middle\">", L + W / 2, p->height - 12); esc(f, p->xlabel); fputs("</text>\n", f); }
    if (p->ylabel) { fprintf(f, "<text transform=\"translate(16,%g) rotate(-90)\" text-anchor=\"middle\">", T + H / 2); esc(f, p->ylabel); fputs("</text>\n", f); }
    fprintf(f, "<clipPath id=\"c%p\"><rect x=\"%g\" y=\"%g\" width=\"%g\" height=\"%g\"/></clipPath>\n", (const void *)p, L, T, W, H);
    for (int k = 0; k < p->nseries; k++) {
        const tb_plot_series *s = &p->s[k];
        fprintf(f, "<g clip-path=\"url(#c%p)\">", (const void *)p);
        if (s->kind == TB_PLOT_LINE) {
            int open = 0;
            for (size_t i = 0; i < s->n; i++) {
                if (!isfinite(s->x[i]) || !isfinite(s->y[i])) {
                    if (open) fprintf(f, "\" fill=\"none\" stroke=\"%s\" stroke-width=\"1.5\"%s/>", s->color, s->dashed ? " stroke-dasharray=\"6,4\"" : "");
                    open = 0;
                    continue;
                }
                if (!open) { fputs("<polyline points=\"", f); open = 1; }
                fprintf(f, "%.1f,%.1f ", PX(s->x[i]), PY(s->y[i]));
            }
            if (open) fprintf(f, "\" fill=\"none\" stroke=\"%s\" stroke-width=\"1.5\"%s/>", s->color, s->dashed ? " stroke-dasharray=\"6,4\"" : "");
        } else {
            for (size_t i = 0; i < s->n; i++) {
                if (!isfinite(s->x[i]) || !isfinite(s->y[i])) continue;
                if (s->kind == TB_PLOT_ERRBAR && s->yerr && isfinite(s->yerr[i]))
                    fprintf(f, "<line x1=\"%.1f\" y1=\"%.1f\" x2=\"%.1f\" y2=\"%.1f\" stroke=\"%s\"/>",
                            PX(s->x[i]), PY(s->y[i] - s->yerr[i]), PX(s->x[i]), PY(s->y[i] + s->yerr[i]), s->color);
                fprintf(f, "<circle cx=\"%.1f\" cy=\"%.1f\" r=\"%s\" fill=\"%s\"/>", PX(s->x[i]), PY(s->y[i]),
                        s->n > 500 ? "1" : "3", s->color);
            }
        }
        fputs("</g>\n", f);
    }
    int ly = (int)T + 14, nlab = 0;
    for (int k = 0; k < p->nseries; k++) nlab += p->s[k].label != NULL;
    if (nlab)
        fprintf(f, "<rect x=\"%g\" y=\"%g\" width=\"148\" height=\"%d\" fill=\"white\" fill-opacity=\"0.85\" stroke=\"#ccc\"/>\n",
                L + W - 154, T + 2, 16 * nlab + 4);
    for (int k = 0; k < p->nseries; k++) {
        const tb_plot_series *s = &p->s[k];
        if (!s->label) continue;
        fprintf(f, "<line x1=\"%g\" y1=\"%d\" x2=\"%g\" y2=\"%d\" stroke=\"%s\" stroke-width=\"3\"/>", L + W - 150, ly - 4, L + W - 130, ly - 4, s->color);
        fprintf(f, "<text x=\"%g\" y=\"%d\">", L + W - 125, ly);
        esc(f, s->label);
        fputs("</text>\n", f);
        ly += 16;
    }
    fputs("</svg>\n", f);
#undef PX
#undef PY
}

tb_status tb_plot_save(const tb_plot *p, const char *path)
{
    tb_outfile o;
    tb_status st = tb_out_open(&o, path);
    if (st) return st;
    tb_plot_write(p, o.f);
    return tb_out_commit(&o);
}

tb_status tb_plot_save_stack(const tb_plot *const *p, int n, const char *path)
{
    int w = 0, h = 0;
    for (int k = 0; k < n; k++) { if (p[k]->width > w) w = p[k]->width; h += p[k]->height; }
    tb_outfile o;
    tb_status st = tb_out_open(&o, path);
    if (st) return st;
    fprintf(o.f, "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"%d\" height=\"%d\" viewBox=\"0 0 %d %d\">\n", w, h, w, h);
    // Each panel is a nested <svg> viewport moved into place.
    for (int k = 0, y = 0; k < n; y += p[k]->height, k++) {
        fprintf(o.f, "<g transform=\"translate(0,%d)\">\n", y);
        tb_plot_write(p[k], o.f);
        fputs("</g>\n", o.f);
    }
    fputs("</svg>\n", o.f);
    return tb_out_commit(&o);
}
