// The HTML report of a batch output directory: one self-contained page.
#include "tailbeat/report.h"

#include <dirent.h>
#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "csv.h"
#include "outfile.h"
#include "plot.h"

tb_report_opts tb_report_opts_default(void)
{
    tb_report_opts o;
    memset(&o, 0, sizeof o);
    o.compare = tb_compare_opts_default();
    o.identify = true;
    return o;
}

static void esc(FILE *f, const char *s)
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

// A number cell with `digits` significant (g) or fixed (f, negative digits) digits.
static void td_num(FILE *f, double v, int digits)
{
    fputs("<td>", f);
    if (!isfinite(v)) fputs("&ndash;", f);
    else if (digits < 0) fprintf(f, "%.*f", -digits, v);
    else fprintf(f, "%.*g", digits, v);
    fputs("</td>", f);
}

// Copies an SVG document into the page, making its element ids unique
// (every plot names its clip path the same way).
static int g_svg_count;
static void inline_svg_text(FILE *f, const char *text)
{
    char pre[32];
    snprintf(pre, sizeof pre, "s%d_", ++g_svg_count);
    for (const char *p = text; *p;) {
        if (strncmp(p, "id=\"", 4) == 0) { fputs("id=\"", f); fputs(pre, f); p += 4; continue; }
        if (strncmp(p, "url(#", 5) == 0) { fputs("url(#", f); fputs(pre, f); p += 5; continue; }
        if (strncmp(p, "<?xml", 5) == 0) { const char *e = strstr(p, "?>"); p = e ? e + 2 : p + 5; continue; }
        fputc(*p++, f);
    }
}

static char *slurp(const char *path, size_t *len)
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

static bool inline_svg_file(FILE *f, const char *path)
{
    char *t = slurp(path, NULL);
    if (!t) return false;
    fputs("<figure>", f);
    inline_svg_text(f, t);
    fputs("</figure>\n", f);
    free(t);
    return true;
}

static void base64(FILE *f, const unsigned char *b, size_t n)
{
    static const char A[] = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    for (size_t i = 0; i < n; i += 3) {
        unsigned v = (unsigned)b[i] << 16 | (i + 1 < n ? (unsigned)b[i + 1] << 8 : 0) | (i + 2 < n ? b[i + 2] : 0);
        fputc(A[v >> 18 & 63], f);
        fputc(A[v >> 12 & 63], f);
        fputc(i + 1 < n ? A[v >> 6 & 63] : '=', f);
        fputc(i + 2 < n ? A[v & 63] : '=', f);
    }
}

// Thumbnail of one trial: the overlay PNG (data: URI), else its path as SVG.
static void thumbnail(FILE *f, const char *outdir, const char *overlay, const char *traj)
{
    char path[8400];
    if (overlay[0]) {
        if (overlay[0] == '/') snprintf(path, sizeof path, "%s", overlay);
        else snprintf(path, sizeof path, "%s/%s", outdir, overlay);
        size_t n;
        char *png = slurp(path, &n);
        if (png && n > 8 && memcmp(png, "\x89PNG", 4) == 0) {
            fputs("<img class=\"thumb\" alt=\"track overlay\" src=\"data:image/png;base64,", f);
            base64(f, (const unsigned char *)png, n);
            fputs("\">", f);
            free(png);
            return;
        }
        free(png);
    }
    if (!traj[0]) { fputs("&ndash;", f); return; }
    if (traj[0] == '/') snprintf(path, sizeof path, "%s", traj);
    else snprintf(path, sizeof path, "%s/%s", outdir, traj);
    tb_traj tr;
    if (tb_traj_read(path, &tr)) { tb_clear_error(); fputs("(no trajectory)", f); return; }
    tb_plot p = tb_plot_default();
    p.width = 170;
    p.height = 150;
    p.equal_aspect = 1;
    tb_plot_add(&p, TB_PLOT_LINE, tr.col[TB_COL_X], tr.col[TB_COL_Y], tr.n, NULL, "#1f77b4");
    char *buf = NULL;
    size_t len = 0;
    FILE *m = open_memstream(&buf, &len);
    if (m) {
        tb_plot_write(&p, m);
        fclose(m);
        inline_svg_text(f, buf);
        free(buf);
    }
    tb_traj_free(&tr);
}

static void trials_table(FILE *f, const char *outdir)
{
    char path[4300];
    snprintf(path, sizeof path, "%s/trials.csv", outdir);
    tb_csv c;
    if (tb_csv_open(&c, path)) {
        tb_clear_error();
        fputs("<p>No trials.csv in this directory (not a tailbeat batch output).</p>\n", f);
        return;
    }
    static const char *const COLS[] = {"trial", "group", "kind", "bias_deg", "amp_deg", "freq_hz", "status", "radius_m",
                                       "radius_se_m", "period_s", "period_se_s", "revolutions", "drift_significant",
                                       "speed_mps", "message", "warning"};
    enum { NC = sizeof COLS / sizeof COLS[0] };
    int col[NC];
    for (int k = 0; k < NC; k++) col[k] = tb_csv_col(&c, COLS[k]);
    int co = tb_csv_col(&c, "overlay"), ct = tb_csv_col(&c, "traj");
    fputs("<table><tr><th>track</th>", f);
    for (int k = 0; k < NC; k++) { fputs("<th>", f); esc(f, COLS[k]); fputs("</th>", f); }
    fputs("</tr>\n", f);
    bool eof = false;
    int n = 0;
    while (tb_csv_next(&c, &eof) == TB_OK && !eof) {
        const char *status = col[6] >= 0 ? tb_csv_str(&c, col[6]) : "";
        fprintf(f, "<tr class=\"%s\"><td>", strcmp(status, "ok") == 0 ? "ok" : "bad");
        thumbnail(f, outdir, co >= 0 ? tb_csv_str(&c, co) : "", ct >= 0 ? tb_csv_str(&c, ct) : "");
        fputs("</td>", f);
        for (int k = 0; k < NC; k++) {
            // figures rounded for reading (trials.csv keeps every digit)
            static const int DIG[NC] = {0, 0, 0, 0, 0, 0, 0, -4, 2, -2, 2, -2, 0, -4, 0, 0};
            double v;
            const char *txt = col[k] >= 0 ? tb_csv_str(&c, col[k]) : "";
            if (DIG[k] && txt[0] && tb_parse_double(txt, &v)) td_num(f, v, DIG[k]);
            else { fputs("<td>", f); esc(f, txt); fputs("</td>", f); }
        }
        fputs("</tr>\n", f);
        n++;
    }
    tb_clear_error();
    fputs("</table>\n", f);
    fprintf(f, "<p>%d trial(s).</p>\n", n);
    tb_csv_close(&c);
}

static void summary_table(FILE *f, const tb_summary *s)
{
    fputs("<table><tr><th>group</th><th>bias (deg)</th><th>amp (deg)</th><th>freq (Hz)</th><th>n</th><th>radius (m)</th>"
          "<th>SD</th><th>period (s)</th><th>SD</th><th>speed (m/s)</th><th>&beta;<sub>0</sub> (rad)</th></tr>\n", f);
    for (size_t i = 0; i < s->n; i++) {
        const tb_summary_row *r = &s->rows[i];
        fputs("<tr><td>", f);
        esc(f, r->group);
        fputs("</td>", f);
        td_num(f, r->bias_deg, 6);
        td_num(f, r->amp_deg, 6);
        td_num(f, r->freq_hz, 6);
        fprintf(f, "<td>%d</td>", r->n);
        td_num(f, r->radius_m, -4);
        td_num(f, r->radius_sd_m, -4);
        td_num(f, r->period_s, -2);
        td_num(f, r->period_sd_s, -2);
        td_num(f, r->speed_mps, -4);
        td_num(f, r->beta0_rad, -4);
        fputs("</tr>\n", f);
    }
    fputs("</table>\n", f);
}

static void compare_section(FILE *f, const tb_compare *c, const char *cdir)
{
    if (c->sw.ref_row < 0) fputs("<p>No steady-turning pattern in the summary (no trial covers the revolutions needed): "
                                 "forward swimming only.</p>\n", f);
    else fprintf(f, "<p>Reference pattern: bias %g&deg;, amplitude %g&deg;, %g Hz. Best variant (lowest RMS relative error "
                    "of radius and period): <b>%s</b>.</p>\n", c->sw.ref_bias_deg, c->sw.ref_amp_deg, c->sw.ref_freq_hz,
                 c->best >= 0 ? tb_variant_name(c->best) : "none");
    if (c->best_forward >= 0)
        fprintf(f, "<p>Closest to the forward trials (mean RMS position error): <b>%s</b>.</p>\n", tb_variant_name(c->best_forward));
    fputs("<table><tr><th>variant</th><th>radius RMS %</th><th>period RMS %</th><th>overall %</th><th>bias sweep %</th>"
          "<th>amplitude sweep %</th><th>frequency sweep %</th><th>coefficients</th></tr>\n", f);
    for (int v = 0; v < TB_NVARIANT; v++) {
        const tb_compare_variant *cv = &c->v[v];
        fprintf(f, "<tr%s><td>%s</td>", v == c->best ? " class=\"best\"" : "", tb_variant_name(v));
        if (!cv->present) { fputs("<td colspan=\"6\">absent</td><td>", f); esc(f, cv->note); fputs("</td></tr>\n", f); continue; }
        td_num(f, 100 * cv->rms_radius_rel, -2);
        td_num(f, 100 * cv->rms_period_rel, -2);
        td_num(f, 100 * cv->rms_rel, -2);
        for (int k = 0; k < 3; k++) td_num(f, 100 * cv->sweep_rms_rel[k], -2);
        fputs("<td>", f);
        esc(f, cv->note);
        fputs("</td></tr>\n", f);
    }
    fputs("</table>\n", f);
    static const char *const FIGS[] = {"radius_bias", "period_bias", "radius_amp", "period_amp", "radius_freq", "period_freq",
                                       "forward_x", "forward_y", "forward_path", "forward_err"};
    fputs("<div class=\"figs\">\n", f);
    for (size_t k = 0; k < sizeof FIGS / sizeof FIGS[0]; k++) {
        char p[4400];
        snprintf(p, sizeof p, "%s/%s.svg", cdir, FIGS[k]);
        inline_svg_file(f, p);
    }
    fputs("</div>\n", f);
    if (c->nfw) {
        fputs("<h3>Forward swimming from rest (Fig 11)</h3><table><tr><th>trial</th><th>duration (s)</th>", f);
        for (int v = 0; v < TB_NVARIANT; v++) if (c->v[v].present) fprintf(f, "<th>%s RMS (m)</th>", tb_variant_name(v));
        fputs("</tr>\n", f);
        for (size_t k = 0; k < c->nfw; k++) {
            const tb_forward_cmp *fw = &c->fw[k];
            fputs("<tr><td>", f);
            esc(f, fw->trial);
            fputs("</td>", f);
            td_num(f, fw->n ? fw->t[fw->n - 1] : NAN, -1);
            for (int v = 0; v < TB_NVARIANT; v++) if (c->v[v].present) td_num(f, fw->rms_m[v], -4);
            fputs("</tr>\n", f);
        }
        fputs("</table>\n", f);
    }
    fputs("<h3>Errors per pattern</h3><table><tr><th>variant</th><th>bias</th><th>amp</th><th>freq</th><th>radius (m)</th>"
          "<th>model</th><th>rel. err. %</th><th>period (s)</th><th>model</th><th>rel. err. %</th></tr>\n", f);
    for (int v = 0; v < TB_NVARIANT; v++) {
        const tb_compare_variant *cv = &c->v[v];
        if (!cv->present) continue;
        for (size_t i = 0; i < cv->n; i++) {
            const tb_compare_row *q = &cv->rows[i];
            fprintf(f, "<tr><td>%s</td>", tb_variant_name(v));
            td_num(f, q->bias_deg, 6);
            td_num(f, q->amp_deg, 6);
            td_num(f, q->freq_hz, 6);
            td_num(f, q->radius_m, -4);
            td_num(f, q->radius_model_m, -4);
            td_num(f, 100 * q->radius_rel, -2);
            td_num(f, q->period_s, -2);
            td_num(f, q->period_model_s, -2);
            td_num(f, 100 * q->period_rel, -2);
            fputs("</tr>\n", f);
        }
    }
    fputs("</table>\n", f);
}

static void fit_rows(FILE *f, const char *what, const char *const *names, const tb_fit_result *r)
{
    for (int i = 0; i < r->nparam; i++) {
        fputs("<tr><td>", f);
        esc(f, what);
        fputs("</td><td>", f);
        esc(f, names[i]);
        fputs("</td>", f);
        td_num(f, r->value[i], 5);
        td_num(f, r->se[i], 2);
        fputs("</tr>\n", f);
    }
}

static void law_rows(FILE *f, const char *what, const tb_adapt_law *l)
{
    const char *const n[4] = {"C'_D0", "C'_D1 (1/rad^2)", "K'_D0 (kg m^2)", "K'_D1 (kg m^2/rad)"};
    double v[4] = {l->cd0, l->cd1, l->kd0_kgm2, l->kd1_kgm2}, s[4] = {l->cd0_se, l->cd1_se, l->kd0_se_kgm2, l->kd1_se_kgm2};
    for (int i = 0; i < 4; i++) {
        fputs("<tr><td>", f);
        esc(f, what);
        fprintf(f, "</td><td>%s</td>", n[i]);
        td_num(f, v[i], 5);
        td_num(f, s[i], 2);
        fputs("</tr>\n", f);
    }
}

// The paper's procedure on this campaign: Sec 3.2, then Sec 4.1 (lift 20).
static void identify_section(FILE *f, const tb_summary *s, const tb_compare *c, const tb_report_opts *o)
{
    fputs("<table><tr><th>step</th><th>parameter</th><th>estimate</th><th>SE</th></tr>\n", f);
    if (c->sw.ref_row >= 0) {
        tb_target_steady ref = tb_target_from_summary(&s->rows[c->sw.ref_row]);
        tb_fit_result r;
        tb_robot rb;
        if (tb_identify_reference(&o->compare.robot, TB_LIFT_BETA, &ref, &r, &rb) == TB_OK) {
            static const char *const N[3] = {"C_D", "K_D (kg m^2)", "C_Lbeta (1/rad)"};
            fit_rows(f, "Sec 3.2 at the reference pattern (lift 20)", N, &r);
            tb_target_steady t[32];
            int n = 0;
            for (size_t i = 0; i < s->n && n < 32; i++) {
                const tb_summary_row *q = &s->rows[i];
                if ((tb_sweeps_of(&c->sw, q->bias_deg, q->amp_deg, q->freq_hz) & TB_IN_SWEEP_BIAS) && isfinite(q->radius_m) &&
                    isfinite(q->period_s) && q->bias_deg != 0)
                    t[n++] = tb_target_from_summary(q);
            }
            tb_adapt_row tab[32];
            tb_adapt_law law;
            tb_robot r2;
            if (n >= 2 && tb_identify_adapt(&rb, TB_LIFT_BETA, t, (size_t)n, tab, &law, &r2) == TB_OK)
                law_rows(f, "Sec 4.1 law (29)-(30) from the bias sweep, C_Lbeta fixed", &law);
            else
                fprintf(f, "<tr><td colspan=\"4\">Sec 4.1: not identified (%d usable biases)</td></tr>\n", n);
        } else {
            fputs("<tr><td colspan=\"4\">Sec 3.2 identification failed: ", f);
            esc(f, tb_last_error());
            fputs("</td></tr>\n", f);
        }
    }
    if (c->v[TB_VAR_ADAPTED_BIAS].present && c->nbias_table) law_rows(f, "Sec 4.2 law with lift (31) (adapted_bias)", &c->bias_law);
    fputs("</table>\n", f);
}

static int cmp_str(const void *a, const void *b)
{
    return strcmp(*(char *const *)a, *(char *const *)b);
}

// The first value of "key" in a JSON text, as text (string without quotes);
// "" when absent. Enough for the top-level fields of tailbeat's own output.
static void json_first(const char *json, const char *key, char *buf, size_t cap)
{
    char pat[128];
    snprintf(pat, sizeof pat, "\"%s\"", key);
    buf[0] = '\0';
    const char *p = strstr(json, pat);
    if (!p) return;
    p += strlen(pat);
    while (*p == ' ' || *p == ':' || *p == '\n') p++;
    size_t n = 0;
    if (*p == '"') {
        for (p++; *p && *p != '"' && n + 1 < cap; p++) {
            if (*p == '\\' && p[1]) p++;
            buf[n++] = *p;
        }
    } else {
        while (*p && *p != ',' && *p != '}' && *p != '\n' && n + 1 < cap) buf[n++] = *p++;
    }
    buf[n] = '\0';
}

// Discovery (tailbeat discover --plot OUTDIR/discover -o OUTDIR/discover/discover.json),
// when it was run on this batch: the named effect, the gain, the residual
// signature, the residual plots and the whole result.
static void discover_section(FILE *f, const char *outdir)
{
    char dir[4300], path[4400];
    snprintf(dir, sizeof dir, "%s/discover", outdir);
    snprintf(path, sizeof path, "%s/discover.json", dir);
    char *js = slurp(path, NULL);
    if (!js) {
        fputs("<p>Not run on this batch (<code>tailbeat discover MANIFEST --plot OUTDIR/discover -o "
              "OUTDIR/discover/discover.json</code> adds it here).</p>\n", f);
        return;
    }
    char effect[128], sig[2048], before[64], after[64], red[64], metric[512];
    json_first(js, "effect", effect, sizeof effect);
    json_first(js, "residual_signature", sig, sizeof sig);
    json_first(js, "heldout_rms_before", before, sizeof before);
    json_first(js, "heldout_rms_after", after, sizeof after);
    json_first(js, "reduction_pct", red, sizeof red);
    json_first(js, "metric", metric, sizeof metric);
    fputs("<p>Effect named: <b>", f);
    esc(f, effect);
    fputs("</b>. Held-out error before ", f);
    esc(f, before);
    fputs(", after ", f);
    esc(f, after);
    fputs(" (reduction ", f);
    esc(f, red);
    fputs(" %; ", f);
    esc(f, metric);
    fputs(").</p>\n<p>", f);
    esc(f, sig);
    fputs("</p>\n", f);
    DIR *d = opendir(dir);
    if (d) {
        char *names[64];
        int n = 0;
        struct dirent *e;
        while ((e = readdir(d)) && n < 64) {
            size_t len = strlen(e->d_name);
            if (len > 4 && strcmp(e->d_name + len - 4, ".svg") == 0) names[n++] = strdup(e->d_name);
        }
        closedir(d);
        qsort(names, (size_t)n, sizeof names[0], cmp_str);
        for (int i = 0; i < n; i++) {
            if (names[i]) {
                snprintf(path, sizeof path, "%s/%s", dir, names[i]);
                inline_svg_file(f, path);
            }
            free(names[i]);
        }
    }
    fputs("<details><summary>the whole discovery result (JSON)</summary><pre>", f);
    esc(f, js);
    fputs("</pre></details>\n", f);
    free(js);
}

static const char CSS[] =
    "body{font-family:sans-serif;margin:2em;color:#222;max-width:1400px}"
    "table{border-collapse:collapse;margin:1em 0;font-size:13px}"
    "td,th{border:1px solid #ccc;padding:3px 6px;text-align:right;vertical-align:middle}"
    "th{background:#f0f0f0}tr.bad{background:#fde8e8}tr.best{background:#e8f6e8}"
    ".figs figure{display:inline-block;margin:4px}img.thumb{width:170px;height:auto}"
    ".note{color:#555;font-size:13px}pre{background:#f6f6f6;padding:8px}";

tb_status tb_report_write(const char *outdir, const char *html, const tb_report_opts *opts)
{
    tb_report_opts def = tb_report_opts_default();
    const tb_report_opts *o = opts ? opts : &def;
    char path[4300], cdir[4300];
    struct stat sb;
    if (stat(outdir, &sb) != 0 || !S_ISDIR(sb.st_mode)) return tb_fail(TB_ERR_INPUT, "%s: not a directory", outdir);
    if (!html) { snprintf(path, sizeof path, "%s/report.html", outdir); html = path; }
    snprintf(cdir, sizeof cdir, "%s/compare", outdir);
    tb_summary s = {0, NULL};
    tb_forward_set fs = {0, NULL, NULL};
    tb_compare c;
    memset(&c, 0, sizeof c);
    c.best = -1;
    char sumpath[4300];
    snprintf(sumpath, sizeof sumpath, "%s/summary.csv", outdir);
    // Every trial failed: the summary is empty, but the page still shows the
    // trials and why they failed.
    tb_status st = tb_summary_read_ex(sumpath, true, &s);
    if (st == TB_OK && s.n > 0) st = tb_forward_set_add_batch(&fs, outdir, true);
    // A comparison that cannot be made is reported on the page, not fatal.
    bool have_c = false;
    char cmp_err[1024] = "";
    if (st == TB_OK && s.n == 0)
        snprintf(cmp_err, sizeof cmp_err, "the measured summary %.900s has no rows (no trial succeeded)", sumpath);
    else if (st == TB_OK) {
        tb_status cs = tb_compare_run(&s, fs.in, fs.n, &o->compare, &c);
        have_c = cs == TB_OK;
        if (cs == TB_OK) cs = tb_compare_save(&c, cdir);
        if (cs) snprintf(cmp_err, sizeof cmp_err, "%s", tb_last_error());
    }
    tb_outfile of;
    if (st == TB_OK) st = tb_out_open(&of, html);
    if (st == TB_OK) {
        FILE *f = of.f;
        g_svg_count = 0;
        char title[4400];
        snprintf(title, sizeof title, "tailbeat report: %s", outdir);
        const char *t = o->title ? o->title : title;
        fputs("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>", f);
        esc(f, t);
        fprintf(f, "</title><style>%s</style></head><body>\n<h1>", CSS);
        esc(f, t);
        fputs("</h1>\n<p class=\"note\">Made by tailbeat from the batch output in <code>", f);
        esc(f, outdir);
        fputs("</code>. Model: the paper's robotic-fish model (Lighthill tail, body drag and lift); variants fixed_beta "
              "(Sec 3.2), adapted_beta (29)-(30), fixed_bias (lift 31), adapted_bias (lift 31 with its own law). "
              "Data labelled <code># synthetic: true</code> in its trajectories is simulated, not measured.</p>\n", f);
        fputs("<h2>Trials</h2>\n", f);
        trials_table(f, outdir);
        fputs("<h2>Measured summary</h2>\n", f);
        summary_table(f, &s);
        fputs("<h2>Model against experiment</h2>\n", f);
        if (have_c && !cmp_err[0]) compare_section(f, &c, cdir);
        else { fputs("<p>No comparison: ", f); esc(f, cmp_err); fputs("</p>\n", f); }
        fputs("<h2>Identified parameters</h2>\n", f);
        if (!have_c) fputs("<p>Not identified (no comparison).</p>\n", f);
        else if (o->identify) identify_section(f, &s, &c, o);
        else fputs("<p>Identification skipped (--no-identify).</p>\n", f);
        fputs("<h2>What the model gets wrong (discovery)</h2>\n", f);
        discover_section(f, outdir);
        snprintf(path, sizeof path, "%s/errors.txt", outdir);
        char *errs = slurp(path, NULL);
        if (errs && errs[0]) {
            fputs("<h2>Skipped rows and failed trials</h2><pre>", f);
            esc(f, errs);
            fputs("</pre>\n", f);
        }
        free(errs);
        fputs("</body></html>\n", f);
        st = tb_out_commit(&of);
    }
    if (have_c) tb_compare_free(&c);
    tb_forward_set_free(&fs);
    tb_summary_free(&s);
    return st;
}
