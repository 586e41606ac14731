// SVG plots: axes with "nice" ticks, series, legend.
#include "plot.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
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

static void esc(FILE *f, const char *s)
{
    for (; s && *s; s++) {
        if (*s == '<') fputs("&lt;", f);
        else if (*s == '>') fputs("&gt;", f);
        else if (*s == '&') fputs("&amp;", f);
        else fputc(*s, f);
    }
}

// One axis: data range, tick step and the decimals its labels need.
typedef struct axis {
    double lo, hi, step;
    int decimals;
    double label_px; // widest tick label (estimated)
} axis;

// Everything tb_plot_write lays out: margins, plot area, axes.
typedef struct layout {
    double L, R, T, B, W, H, font;
    axis x, y;
    double lx, ly, lw, lh; // the legend's box (lw 0: no legend)
} layout;

// Width of a text in pixels at font size `font` (sans-serif digits and
// letters are at most ~0.62 em wide on average; 0.65 keeps a margin).
static double text_px(const char *s, double font)
{
    size_t n = 0;
    for (; *s; s++) n += ((unsigned char)*s & 0xC0) != 0x80; // UTF-8 characters
    return 0.65 * font * (double)n;
}

static void tick_label(char *buf, size_t cap, double v, int decimals)
{
    snprintf(buf, cap, "%.*f", decimals, fabs(v) < 1e-12 ? 0.0 : v);
}

// Next "nice" step after st: 1, 2, 5, 10, 20, ...
static double next_step(double st)
{
    double mag = pow(10, floor(log10(st) + 1e-9)), f = st / mag;
    return (f < 1.5 ? 2 : f < 3.5 ? 5 : 10) * mag;
}

static int tick_count(const axis *a, double st)
{
    return (int)(floor(a->hi / st + 1e-9) - ceil(a->lo / st - 1e-9)) + 1;
}

// Chooses the step: at most `maxt` ticks, labels `gap` pixels apart at least
// (horizontal axis: their widths; vertical: the font height).
static void choose_ticks(axis *a, double len_px, int maxt, int horizontal, double font)
{
    double span = a->hi - a->lo, st = pow(10, floor(log10(span / maxt)));
    for (int guard = 0; guard < 60; guard++, st = next_step(st)) {
        a->decimals = st >= 1 ? 0 : (int)ceil(-log10(st) - 1e-9);
        double wmax = 0;
        for (double v = ceil(a->lo / st - 1e-9) * st; v <= a->hi + 1e-9 * st; v += st) {
            char b[64];
            tick_label(b, sizeof b, v, a->decimals);
            wmax = fmax(wmax, text_px(b, font));
        }
        a->label_px = wmax;
        int n = tick_count(a, st);
        double spacing = n > 1 ? len_px * st / span : len_px;
        double need = horizontal ? wmax + 0.8 * font : 1.6 * font;
        if (n <= maxt && spacing >= need) break;
    }
    a->step = st;
}

// The data's range with a margin; `headroom` (a fraction of the y span) is
// added on top, where a legend that fits nowhere else then goes.
static void data_range(const tb_plot *p, double headroom, axis *x, axis *y)
{
    double x0 = INFINITY, x1 = -INFINITY, y0 = INFINITY, y1 = -INFINITY;
    for (int k = 0; k < p->nseries; k++) {
        const tb_plot_series *s = &p->s[k];
        for (size_t i = 0; i < s->n; i++) {
            double e = (s->kind == TB_PLOT_ERRBAR && s->yerr && isfinite(s->yerr[i])) ? s->yerr[i] : 0;
            if (!isfinite(s->x[i]) || !isfinite(s->y[i])) continue;
            x0 = fmin(x0, s->x[i]);
            x1 = fmax(x1, s->x[i]);
            y0 = fmin(y0, s->y[i] - e);
            y1 = fmax(y1, s->y[i] + e);
        }
    }
    if (!isfinite(x0)) { x0 = 0; x1 = 1; y0 = 0; y1 = 1; }
    if (x1 - x0 < 1e-12) { double m = fabs(x0) > 0 ? fabs(x0) * 0.1 : 0.5; x0 -= m; x1 += m; }
    if (y1 - y0 < 1e-12) { double m = fabs(y0) > 0 ? fabs(y0) * 0.1 : 0.5; y0 -= m; y1 += m; }
    double padx = 0.04 * (x1 - x0), pady = 0.06 * (y1 - y0);
    x->lo = x0 - padx; x->hi = x1 + padx;
    y->lo = y0 - pady; y->hi = y1 + pady + headroom * (y1 - y0);
}

// Margins from the labels, the equal-aspect range, then the ticks; twice,
// since the y labels' width sets the left margin and that the scale.
static layout plot_layout(const tb_plot *p, double headroom)
{
    layout g;
    memset(&g, 0, sizeof g);
    g.font = p->font_px > 0 ? p->font_px : 12;
    int maxt = p->max_ticks > 0 ? p->max_ticks : 6;
    axis x0, y0;
    data_range(p, headroom, &x0, &y0);
    double ylab = 4 * g.font, xlab = 4 * g.font; // first guess of the tick labels' widths
    for (int pass = 0; pass < 2; pass++) {
        g.x = x0;
        g.y = y0;
        g.L = ylab + 0.6 * g.font + (p->ylabel ? 1.6 * g.font : 0) + 2;
        g.R = 0.5 * xlab + 0.5 * g.font; // the last x label is centred on the right edge
        g.T = p->title ? 2.2 * g.font + 6 : g.font;
        g.B = 1.6 * g.font + (p->xlabel ? 1.5 * g.font : 0) + 2;
        g.W = p->width - g.L - g.R;
        g.H = p->height - g.T - g.B;
        if (p->equal_aspect) {
            double sx = g.W / (g.x.hi - g.x.lo), sy = g.H / (g.y.hi - g.y.lo), sc = sx < sy ? sx : sy;
            double cx = 0.5 * (g.x.lo + g.x.hi), cy = 0.5 * (g.y.lo + g.y.hi);
            g.x.lo = cx - 0.5 * g.W / sc; g.x.hi = cx + 0.5 * g.W / sc;
            g.y.lo = cy - 0.5 * g.H / sc; g.y.hi = cy + 0.5 * g.H / sc;
        }
        choose_ticks(&g.x, g.W, maxt, 1, g.font);
        choose_ticks(&g.y, g.H, maxt, 0, g.font);
        ylab = g.y.label_px;
        xlab = g.x.label_px;
    }
    return g;
}

// FNV-1a over the plot's content: an id that is the same for the same plot.
static unsigned long long content_hash(const tb_plot *p)
{
    unsigned long long h = 1469598103934665603ULL;
#define MIX(ptr, len) for (size_t i_ = 0; i_ < (len); i_++) { h ^= ((const unsigned char *)(ptr))[i_]; h *= 1099511628211ULL; }
    int dims[4] = {p->width, p->height, p->nseries, p->equal_aspect};
    MIX(dims, sizeof dims);
    for (int k = 0; k < p->nseries; k++) {
        const tb_plot_series *s = &p->s[k];
        MIX(&s->kind, sizeof s->kind);
        MIX(s->x, s->n * sizeof *s->x);
        MIX(s->y, s->n * sizeof *s->y);
        if (s->label) MIX(s->label, strlen(s->label));
    }
#undef MIX
    return h;
}

#define PX(v) (g->L + ((v) - g->x.lo) / (g->x.hi - g->x.lo) * g->W)
#define PY(v) (g->T + g->H - ((v) - g->y.lo) / (g->y.hi - g->y.lo) * g->H)

static void write_axes(const tb_plot *p, const layout *g, FILE *f)
{
    char b[64];
    fprintf(f, "<rect x=\"%.1f\" y=\"%.1f\" width=\"%.1f\" height=\"%.1f\" fill=\"none\" stroke=\"#444\"/>\n", g->L, g->T, g->W, g->H);
    double st = g->x.step;
    for (double v = ceil(g->x.lo / st - 1e-9) * st; v <= g->x.hi + 1e-9 * st; v += st) {
        tick_label(b, sizeof b, v, g->x.decimals);
        fprintf(f, "<line x1=\"%.1f\" y1=\"%.1f\" x2=\"%.1f\" y2=\"%.1f\" stroke=\"#ddd\"/>", PX(v), g->T, PX(v), g->T + g->H);
        fprintf(f, "<text x=\"%.1f\" y=\"%.1f\" text-anchor=\"middle\">%s</text>\n", PX(v), g->T + g->H + 1.1 * g->font, b);
    }
    st = g->y.step;
    for (double v = ceil(g->y.lo / st - 1e-9) * st; v <= g->y.hi + 1e-9 * st; v += st) {
        tick_label(b, sizeof b, v, g->y.decimals);
        fprintf(f, "<line x1=\"%.1f\" y1=\"%.1f\" x2=\"%.1f\" y2=\"%.1f\" stroke=\"#ddd\"/>", g->L, PY(v), g->L + g->W, PY(v));
        fprintf(f, "<text x=\"%.1f\" y=\"%.1f\" text-anchor=\"end\">%s</text>\n", g->L - 0.4 * g->font, PY(v) + 0.35 * g->font, b);
    }
    if (p->xlabel) {
        fprintf(f, "<text x=\"%.1f\" y=\"%.1f\" text-anchor=\"middle\">", g->L + g->W / 2, p->height - 0.4 * g->font);
        esc(f, p->xlabel);
        fputs("</text>\n", f);
    }
    if (p->ylabel) {
        fprintf(f, "<text transform=\"translate(%.1f,%.1f) rotate(-90)\" text-anchor=\"middle\">", 1.1 * g->font, g->T + g->H / 2);
        esc(f, p->ylabel);
        fputs("</text>\n", f);
    }
}

// Douglas-Peucker on the run a..b of a line in pixels: the vertices that
// stay more than a tenth of a pixel off the simplified line (a dense track
// of thousands of samples draws the same with a few hundred). Fills keep
// (ascending) and returns their count; stack holds 2 (b - a + 1) indices.
static size_t simplify(const tb_plot_series *s, const layout *g, size_t a, size_t b, size_t *keep, size_t *stack)
{
    const double tol = 0.1;
    size_t nk = 0, top = 0;
    unsigned char *mark = calloc(b - a + 1, 1);
    if (!mark) return 0;
    mark[0] = mark[b - a] = 1;
    stack[top++] = a;
    stack[top++] = b;
    while (top) {
        size_t j = stack[--top], i = stack[--top];
        double x0 = PX(s->x[i]), y0 = PY(s->y[i]), dx = PX(s->x[j]) - x0, dy = PY(s->y[j]) - y0, len = hypot(dx, dy);
        double worst = -1;
        size_t at = i;
        for (size_t k = i + 1; k < j; k++) {
            double ex = PX(s->x[k]) - x0, ey = PY(s->y[k]) - y0;
            double d = len > 0 ? fabs(ex * dy - ey * dx) / len : hypot(ex, ey);
            if (d > worst) { worst = d; at = k; }
        }
        if (worst > tol) {
            mark[at - a] = 1;
            stack[top++] = i; stack[top++] = at;
            stack[top++] = at; stack[top++] = j;
        }
    }
    for (size_t k = a; k <= b; k++) if (mark[k - a]) keep[nk++] = k;
    free(mark);
    return nk;
}

// Whether the segment p..q (pixels) meets the box (Liang-Barsky clipping).
static int segment_hits(double px, double py, double qx, double qy, double x0, double y0, double x1, double y1)
{
    double t0 = 0, t1 = 1, d[2] = {qx - px, qy - py};
    double pp[4] = {-d[0], d[0], -d[1], d[1]}, qq[4] = {px - x0, x1 - px, py - y0, y1 - py};
    for (int k = 0; k < 4; k++) {
        if (pp[k] == 0) { if (qq[k] < 0) return 0; continue; }
        double t = qq[k] / pp[k];
        if (pp[k] < 0) { if (t > t1) return 0; if (t > t0) t0 = t; }
        else { if (t < t0) return 0; if (t < t1) t1 = t; }
    }
    return 1;
}

// How many marks and line segments of the data a box (pixels) would cover,
// with the markers' radius and a little air around it.
static int box_hits(const tb_plot *p, const layout *g, double x0, double y0, double x1, double y1)
{
    int hits = 0;
    for (int k = 0; k < p->nseries; k++) {
        const tb_plot_series *s = &p->s[k];
        double r = s->kind == TB_PLOT_LINE ? 2 : 4;
        double a0 = x0 - r, b0 = y0 - r, a1 = x1 + r, b1 = y1 + r;
        for (size_t i = 0; i < s->n; i++) {
            if (!isfinite(s->x[i]) || !isfinite(s->y[i])) continue;
            double px = PX(s->x[i]), py = PY(s->y[i]);
            if (s->kind == TB_PLOT_LINE) {
                if (i + 1 < s->n && isfinite(s->x[i + 1]) && isfinite(s->y[i + 1]))
                    hits += segment_hits(px, py, PX(s->x[i + 1]), PY(s->y[i + 1]), a0, b0, a1, b1);
                else hits += px >= a0 && px <= a1 && py >= b0 && py <= b1;
                continue;
            }
            hits += px >= a0 && px <= a1 && py >= b0 && py <= b1;
            if (s->kind == TB_PLOT_ERRBAR && s->yerr && isfinite(s->yerr[i]))
                hits += segment_hits(px, PY(s->y[i] - s->yerr[i]), px, PY(s->y[i] + s->yerr[i]), a0, b0, a1, b1);
        }
    }
    return hits;
}

// The legend's size, and a place for it in a corner of the plot area that
// covers no data: the first free one of top right, top left, bottom right,
// bottom left. Returns the data it covers at the best place (0: free).
static int place_legend(const tb_plot *p, layout *g)
{
    int nlab = 0;
    double wmax = 0;
    for (int k = 0; k < p->nseries; k++) {
        if (!p->s[k].label) continue;
        nlab++;
        wmax = fmax(wmax, text_px(p->s[k].label, g->font));
    }
    g->lw = 0;
    if (!nlab) return 0;
    g->lw = wmax + 2.6 * g->font;
    g->lh = 1.35 * g->font * nlab + 0.4 * g->font;
    double xs[2] = {g->L + g->W - g->lw - 4, g->L + 4}, ys[2] = {g->T + 4, g->T + g->H - g->lh - 4};
    int best = -1, bh = 0;
    for (int c = 0; c < 4; c++) {
        double x = xs[c & 1], y = ys[c >> 1];
        int h = box_hits(p, g, x, y, x + g->lw, y + g->lh);
        if (best < 0 || h < bh) { best = c; bh = h; }
        if (!h) break;
    }
    g->lx = xs[best & 1];
    g->ly = ys[best >> 1];
    return bh;
}

static void write_series(const tb_plot_series *s, const layout *g, const char *clip, FILE *f)
{
    fprintf(f, "<g class=\"series\" clip-path=\"url(#%s)\">", clip);
    const char *dash = s->dashed ? " stroke-dasharray=\"6,4\"" : "";
    if (s->kind == TB_PLOT_LINE) {
        // each finite run of the line, its vertices thinned to what shows
        size_t *keep = malloc((s->n + 1) * sizeof *keep), *stack = malloc(2 * (s->n + 1) * sizeof *stack);
        for (size_t a = 0; a < s->n;) {
            if (!isfinite(s->x[a]) || !isfinite(s->y[a])) { a++; continue; }
            size_t b = a;
            while (b + 1 < s->n && isfinite(s->x[b + 1]) && isfinite(s->y[b + 1])) b++;
            size_t nk = keep && stack ? simplify(s, g, a, b, keep, stack) : 0;
            fputs("<polyline points=\"", f);
            if (nk) for (size_t k = 0; k < nk; k++) fprintf(f, "%.1f,%.1f ", PX(s->x[keep[k]]), PY(s->y[keep[k]]));
            else for (size_t i = a; i <= b; i++) fprintf(f, "%.1f,%.1f ", PX(s->x[i]), PY(s->y[i]));
            fprintf(f, "\" fill=\"none\" stroke=\"%s\" stroke-width=\"1.5\"%s/>", s->color, dash);
            a = b + 1;
        }
        free(keep);
        free(stack);
    } else {
        // dense markers (r 1 px) closer than half a pixel to the last one drawn add nothing
        double lx = NAN, ly = NAN;
        for (size_t i = 0; i < s->n; i++) {
            if (!isfinite(s->x[i]) || !isfinite(s->y[i])) continue;
            if (s->n > 500 && s->kind == TB_PLOT_POINTS && hypot(PX(s->x[i]) - lx, PY(s->y[i]) - ly) < 0.5) continue;
            lx = PX(s->x[i]);
            ly = PY(s->y[i]);
            if (s->kind == TB_PLOT_ERRBAR && s->yerr && isfinite(s->yerr[i]))
                fprintf(f, "<line x1=\"%.1f\" y1=\"%.1f\" x2=\"%.1f\" y2=\"%.1f\" stroke=\"%s\"/>", PX(s->x[i]),
                        PY(s->y[i] - s->yerr[i]), PX(s->x[i]), PY(s->y[i] + s->yerr[i]), s->color);
            fprintf(f, "<circle cx=\"%.1f\" cy=\"%.1f\" r=\"%s\" fill=\"%s\"/>", PX(s->x[i]), PY(s->y[i]), s->n > 500 ? "1" : "3",
                    s->color);
        }
    }
    fputs("</g>\n", f);
}

// The legend at the place place_legend() found, as wide as its longest label.
static void write_legend(const tb_plot *p, const layout *g, FILE *f)
{
    if (!(g->lw > 0)) return;
    double line = 1.35 * g->font, x = g->lx, y = g->ly;
    fprintf(f, "<g class=\"legend\"><rect x=\"%.1f\" y=\"%.1f\" width=\"%.1f\" height=\"%.1f\" fill=\"white\" "
               "fill-opacity=\"0.85\" stroke=\"#ccc\"/>\n", x, y, g->lw, g->lh);
    double ly = y + line;
    for (int k = 0; k < p->nseries; k++) {
        const tb_plot_series *s = &p->s[k];
        if (!s->label) continue;
        fprintf(f, "<line x1=\"%.1f\" y1=\"%.1f\" x2=\"%.1f\" y2=\"%.1f\" stroke=\"%s\" stroke-width=\"3\"/>", x + 0.3 * g->font,
                ly - 0.35 * g->font, x + 1.9 * g->font, ly - 0.35 * g->font, s->color);
        fprintf(f, "<text x=\"%.1f\" y=\"%.1f\">", x + 2.2 * g->font, ly);
        esc(f, s->label);
        fputs("</text>\n", f);
        ly += line;
    }
    fputs("</g>\n", f);
}

void tb_plot_write(const tb_plot *p, FILE *f)
{
    // no corner free: room made above the data, as much as the legend needs
    static const double HEADROOM[] = {0, 0.15, 0.3, 0.5, 0.8, 1.2};
    layout g;
    for (size_t k = 0; k < sizeof HEADROOM / sizeof HEADROOM[0]; k++) {
        g = plot_layout(p, HEADROOM[k]);
        if (place_legend(p, &g) == 0) break;
    }
    char clip[40];
    snprintf(clip, sizeof clip, "c%016llx", content_hash(p));
    fprintf(f, "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"%d\" height=\"%d\" viewBox=\"0 0 %d %d\" "
               "font-family=\"sans-serif\" font-size=\"%g\">\n", p->width, p->height, p->width, p->height, g.font);
    fprintf(f, "<rect width=\"100%%\" height=\"100%%\" fill=\"white\"/>\n");
    if (p->title) {
        fprintf(f, "<text x=\"%.1f\" y=\"%.1f\" text-anchor=\"middle\" font-size=\"%g\">", g.L + g.W / 2, 1.6 * g.font, g.font + 2);
        esc(f, p->title);
        fputs("</text>\n", f);
    }
    write_axes(p, &g, f);
    fprintf(f, "<clipPath id=\"%s\"><rect x=\"%.1f\" y=\"%.1f\" width=\"%.1f\" height=\"%.1f\"/></clipPath>\n", clip, g.L, g.T, g.W, g.H);
    for (int k = 0; k < p->nseries; k++) write_series(&p->s[k], &g, clip, f);
    write_legend(p, &g, f);
    fputs("</svg>\n", f);
}
#undef PX
#undef PY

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
