// The report's tables: trials (thumbnail, orbit warnings beside the radius),
// measured summary, comparison with the paper's variants and the paper's
// identification (Secs 3.2, 4.1, 4.2) when the campaign turns steadily.
#include <ctype.h>
#include <limits.h>
#include <math.h>
#include <strings.h>
#include <stdlib.h>
#include <string.h>

#include "plot.h"
#include "report_sections.h"
#include "tailbeat/fmt.h"

static const char DASH[] = "\xe2\x80\x93";

// How a pattern's SE is made (batch.c, mean_se), said under every table of means.
static const char SE_NOTE[] =
    "<p class=\"note\">SE of a pattern's mean over its n repetitions: from 4 repetitions on, their standard deviation "
    "/ &radic;n; with 2 or 3, whose spread is itself poorly known, that standard deviation is never taken below the "
    "trials' own orbit-fit SEs (their root mean square) before dividing by &radic;n; with 1, the trial's own SE.</p>\n";

// The SE of a pattern's mean radius and period from the summary (its SD / sqrt n without one).
static void pattern_se(const rp_page *pg, const tb_compare_row *q, double *rse, double *pse)
{
    double sq = sqrt(q->n > 0 ? q->n : 1);
    *rse = q->radius_sd_m / sq;
    *pse = q->period_sd_s / sq;
    for (size_t i = 0; i < pg->s.n; i++) {
        const tb_summary_row *r = &pg->s.rows[i];
        if (r->bias_deg != q->bias_deg || r->amp_deg != q->amp_deg || r->freq_hz != q->freq_hz) continue;
        if (r->radius_se_m > 0) *rse = r->radius_se_m;
        if (r->period_se_s > 0) *pse = r->period_se_s;
        break;
    }
}

static void resolve(char *buf, size_t cap, const char *outdir, const char *p)
{
    if (p[0] == '/') snprintf(buf, cap, "%s", p);
    else snprintf(buf, cap, "%s/%s", outdir, p);
}

// The path of `target` as seen from the page's folder (relative when both
// resolve, else absolute), for a link that survives moving both together.
static void link_path(char *buf, size_t cap, const rp_page *pg, const char *target)
{
    char t[PATH_MAX], h[PATH_MAX + 1];
    if (!realpath(target, t) || !pg->html_dir || !realpath(pg->html_dir, h)) { snprintf(buf, cap, "%s", target); return; }
    strcat(h, "/");
    // the folders both paths start with ("/a/b/" of /a/b/c.png and /a/b/d/)
    size_t common = 0;
    for (size_t k = 0; t[k] && t[k] == h[k]; k++) if (t[k] == '/') common = k + 1;
    buf[0] = '\0';
    for (const char *p = h + common; *p; p++) if (*p == '/') strncat(buf, "../", cap - strlen(buf) - 1);
    strncat(buf, t + common, cap - strlen(buf) - 1);
}

// Thumbnail of one trial, 150 x 110 px: the track drawn at equal aspect with
// at most 3 ticks per axis, linked to the video frame with the track over it
// (the overlay PNG, when there is one). The overlays are not embedded: a
// dark pool frame at thumbnail size shows nothing, and 15 of them make the
// page over 1 MB.
static void thumbnail(rp_page *pg, const char *overlay, const char *traj)
{
    FILE *f = pg->f;
    char path[8400], href[8400];
    if (!traj[0]) { fputs(DASH, f); return; }
    resolve(path, sizeof path, pg->outdir, traj);
    tb_traj tr;
    if (tb_traj_read(path, &tr)) { tb_clear_error(); fputs("(no trajectory)", f); return; }
    tb_plot p = tb_plot_default();
    p.width = 150;
    p.height = 110;
    p.equal_aspect = 1;
    p.max_ticks = 3;
    p.font_px = 10;
    tb_plot_add(&p, TB_PLOT_LINE, tr.col[TB_COL_X], tr.col[TB_COL_Y], tr.n, NULL, "#1f77b4");
    bool link = false;
    if (overlay[0]) {
        resolve(path, sizeof path, pg->outdir, overlay);
        FILE *o = fopen(path, "rb");
        if (o) {
            fclose(o);
            link_path(href, sizeof href, pg, path);
            fputs("<a href=\"", f);
            rp_esc(f, href);
            fputs("\" title=\"the video frame with the track drawn over it\">", f);
            link = true;
        }
    }
    rp_inline_plot(pg, &p, "th");
    if (link) fputs("<small>frame</small></a>", f);
    tb_traj_free(&tr);
}

// A message from trials.csv, with a stray "nan" or "inf" (a bound that could
// not be computed) said in words.
static void esc_message(FILE *f, const char *s)
{
    for (size_t i = 0; s && s[i]; i++) {
        bool start = i == 0 || !(isalnum((unsigned char)s[i - 1]) || s[i - 1] == '_');
        // strncasecmp stops at the end of s: s[i + 3] is read only after 3 matching characters
        if (start && (strncasecmp(s + i, "nan", 3) == 0 || strncasecmp(s + i, "inf", 3) == 0) &&
            !isalnum((unsigned char)s[i + 3])) {
            fputs("unknown", f);
            i += 2;
            continue;
        }
        char c[2] = {s[i], '\0'};
        rp_esc(f, c);
    }
}

// Why a trial's radius and period are not ordinary results ("" when they are).
static void orbit_caveat(const rp_page *pg, int i, char *buf, size_t cap)
{
    double rev = rp_cell_num(pg, i, RT_REV);
    const char *w = rp_cell(pg, i, RT_WARNING);
    char r[32];
    buf[0] = '\0';
    if (rp_cell_num(pg, i, RT_STRAIGHT) == 1) snprintf(buf, cap, "straight");
    else if (isfinite(rev) && rev < 1)
        snprintf(buf, cap, "less than one revolution (%s)", tb_fmt_value(r, sizeof r, rev, 2, NULL));
    else if (strstr(w, "not stationary")) snprintf(buf, cap, "not stationary");
    else if (rp_cell_num(pg, i, RT_STEADY) == 0) snprintf(buf, cap, "not steady");
}

// Radius or period of a trial, marked when the orbit's caveat applies.
static void orbit_cell(FILE *f, double v, const char *text, const char *caveat, bool say)
{
    if (!isfinite(v)) { rp_td_num(f, NAN, DASH); return; }
    if (!caveat[0]) { rp_td_num(f, v, text); return; }
    fprintf(f, "<td data-v=\"%.9g\" class=\"warn\">", v);
    rp_esc(f, text);
    fputs(" &#9888;", f);
    if (say) { fputs("<br><small>", f); rp_esc(f, caveat); fputs("</small>", f); }
    fputs("</td>", f);
}

static void trial_row(rp_page *pg, int i)
{
    FILE *f = pg->f;
    const char *status = rp_cell(pg, i, RT_STATUS), *id = rp_cell(pg, i, RT_TRIAL);
    char caveat[96], v[96];
    orbit_caveat(pg, i, caveat, sizeof caveat);
    fprintf(f, "<tr class=\"%s\" data-group=\"", strcmp(status, "ok") == 0 ? "ok" : "bad");
    rp_esc(f, rp_cell(pg, i, RT_GROUP));
    fputs("\"><td>", f);
    thumbnail(pg, rp_cell(pg, i, RT_OVERLAY), rp_cell(pg, i, RT_TRAJ));
    fputs("</td>", f);
    // the group is in the filter (and usually in the id): no column for it
    fputs("<td class=\"t\">", f);
    rp_esc(f, id);
    fputs("</td><td class=\"t\">", f);
    rp_esc(f, rp_cell(pg, i, RT_KIND));
    fputs("</td>", f);
    for (int k = RT_BIAS; k <= RT_FREQ; k++) rp_td_num(f, rp_cell_num(pg, i, k), rp_setting(v, sizeof v, rp_cell_num(pg, i, k)));
    fputs("<td class=\"t\">", f);
    rp_esc(f, status);
    fputs("</td>", f);
    double rev = rp_cell_num(pg, i, RT_REV), rad = rp_cell_num(pg, i, RT_RADIUS), per = rp_cell_num(pg, i, RT_PERIOD);
    rp_td_num(f, rev, tb_fmt_value(v, sizeof v, rev, 2, NULL));
    orbit_cell(f, rad, tb_fmt_length(v, sizeof v, rad, rp_cell_num(pg, i, RT_RADIUS_SE)), caveat, true);
    orbit_cell(f, per, tb_fmt_value_se(v, sizeof v, per, rp_cell_num(pg, i, RT_PERIOD_SE), "s"), caveat, false);
    double sp = rp_cell_num(pg, i, RT_SPEED);
    rp_td_num(f, sp, rp_speed(v, sizeof v, sp));
    if (pg->have_disc) {
        double b = rp_disc_trial_num(pg, id, "rms_base_m"), e = rp_disc_trial_num(pg, id, "rms_best_m");
        rp_td_num(f, b, tb_fmt_length(v, sizeof v, b, NAN));
        rp_td_num(f, e, tb_fmt_length(v, sizeof v, e, NAN));
    }
    // the full message and warnings, folded (the row stays one thumbnail high)
    const char *msg = rp_cell(pg, i, RT_MESSAGE), *w = rp_cell(pg, i, RT_WARNING);
    fputs("<td class=\"msg\">", f);
    if (msg[0] || w[0]) {
        fprintf(f, "<details><summary>%s</summary>", w[0] ? "warnings" : "message");
        esc_message(f, msg);
        if (w[0]) { fputs(msg[0] ? "<br>" : "", f); fputs("<span class=\"warn\">", f); esc_message(f, w); fputs("</span>", f); }
        fputs("</details>", f);
    }
    fputs("</td></tr>\n", f);
}

void rp_section_trials(rp_page *pg)
{
    FILE *f = pg->f;
    if (!pg->have_trials) { fputs("<p>No trials.csv in this directory, so no per-trial table.</p>\n", f); return; }
    fprintf(f, "<p>%d trial%s. Radius and period of an orbit with a caveat (less than one revolution, not stationary, "
               "straight) are marked &#9888; and are not results to quote; trials.csv keeps every digit.</p>\n",
            pg->tr.n, pg->tr.n == 1 ? "" : "s");
    fputs("<p class=\"note\">Track: the trial's tracked path (x, y in metres); <i>frame</i> links to the video frame "
          "with the track drawn over it.</p>\n", f);
    fputs("<div class=\"wide\"><table class=\"sortable\"><thead><tr><th>track</th><th class=\"t\">trial</th>"
          "<th class=\"t\">kind</th><th>bias (&deg;)</th><th>amp. (&deg;)</th><th>freq. (Hz)</th>"
          "<th class=\"t\">status</th><th>revolutions</th><th>radius</th><th>period</th><th>speed</th>", f);
    if (pg->have_disc) fputs("<th>base model error</th><th>extended error</th>", f);
    fputs("<th class=\"t\">notes</th></tr></thead><tbody>\n", f);
    for (int i = 0; i < pg->tr.n; i++) trial_row(pg, i);
    fputs("</tbody></table></div>\n", f);
}

void rp_section_summary(rp_page *pg)
{
    FILE *f = pg->f;
    if (!pg->have_summary) { fputs("<p>No summary.csv in this directory.</p>\n", f); return; }
    if (pg->s.n == 0) { fputs("<p>The summary has no rows (no trial succeeded).</p>\n", f); return; }
    bool radius = false;
    for (size_t i = 0; i < pg->s.n; i++) radius |= isfinite(pg->s.rows[i].radius_m);
    if (!radius)
        fprintf(f, "<p>No pattern has a steady radius or period; the summary holds speeds only.</p>\n<details><summary>speed "
                   "and &beta;<sub>0</sub> of the %zu patterns</summary>\n", pg->s.n);
    fputs("<table class=\"sortable\"><thead><tr><th class=\"t\">group</th><th>bias (&deg;)</th><th>amp. (&deg;)</th>"
          "<th>freq. (Hz)</th><th>n</th>", f);
    if (radius) fputs("<th>radius (mean &plusmn; SE)</th><th>period (mean &plusmn; SE)</th>", f);
    fputs("<th>speed</th><th>&beta;<sub>0</sub></th></tr></thead><tbody>\n", f);
    for (size_t i = 0; i < pg->s.n; i++) {
        const tb_summary_row *r = &pg->s.rows[i];
        char v[96];
        double sq = sqrt(r->n > 0 ? r->n : 1);
        fprintf(f, "<tr data-group=\"");
        rp_esc(f, r->group);
        fputs("\"><td class=\"t\">", f);
        rp_esc(f, r->group);
        fputs("</td>", f);
        rp_td_num(f, r->bias_deg, rp_setting(v, sizeof v, r->bias_deg));
        rp_td_num(f, r->amp_deg, rp_setting(v, sizeof v, r->amp_deg));
        rp_td_num(f, r->freq_hz, rp_setting(v, sizeof v, r->freq_hz));
        fprintf(f, "<td>%d</td>", r->n);
        if (radius) {
            rp_td_num(f, r->radius_m, tb_fmt_length(v, sizeof v, r->radius_m, r->radius_se_m > 0 ? r->radius_se_m : r->radius_sd_m / sq));
            rp_td_num(f, r->period_s, tb_fmt_value_se(v, sizeof v, r->period_s, r->period_se_s > 0 ? r->period_se_s : r->period_sd_s / sq, "s"));
        }
        rp_td_num(f, r->speed_mps, rp_speed(v, sizeof v, r->speed_mps));
        rp_td_num(f, r->beta0_rad, tb_fmt_value(v, sizeof v, r->beta0_rad, 3, "rad"));
        fputs("</tr>\n", f);
    }
    fputs(radius ? "</tbody></table>\n" : "</tbody></table></details>\n", f);
    if (radius) fputs(SE_NOTE, f);
}

static bool steady(const rp_page *pg)
{
    return pg->have_c && pg->c.sw.ref_row >= 0;
}

static const char NO_STEADY[] = "No trial completes a turn, so no steady radius or period (Sec 3.2) can be measured";

// The summary has rows but none with a radius: nothing to compare a steady turn with.
static bool no_steady_turn(const rp_page *pg)
{
    if (!pg->have_summary || pg->s.n == 0) return false;
    for (size_t i = 0; i < pg->s.n; i++)
        if (isfinite(pg->s.rows[i].radius_m)) return false;
    return true;
}

void rp_findings_steady(rp_page *pg)
{
    if (!steady(pg)) return;
    const tb_compare *c = &pg->c;
    FILE *f = pg->f;
    if (c->best < 0) { fputs("<p>No variant of the paper's model could be compared with the steady turns.</p>\n", f); return; }
    const tb_compare_variant *cv = &c->v[c->best];
    char a[32], b[32];
    fprintf(f, "<p><b>Against the paper's model</b> (steady turns, Sec 3.2): the closest variant is <b>%s</b>, with RMS "
               "relative errors of %s in radius and %s in period over %zu patterns.</p>\n", tb_variant_name(c->best),
            tb_fmt_value(a, sizeof a, 100 * cv->rms_radius_rel, 2, "%"), tb_fmt_value(b, sizeof b, 100 * cv->rms_period_rel, 2, "%"),
            cv->n);
}

static void variants_table(FILE *f, const tb_compare *c)
{
    static const char *const SW[3] = {"bias", "amplitude", "frequency"};
    fputs("<table><thead><tr><th class=\"t\">variant</th><th>radius RMS</th><th>period RMS</th><th>overall</th>", f);
    for (int k = 0; k < 3; k++) if (c->v[c->best >= 0 ? c->best : 0].sweep_n[k] > 1) fprintf(f, "<th>%s sweep</th>", SW[k]);
    fputs("<th class=\"t\">coefficients</th></tr></thead><tbody>\n", f);
    for (int v = 0; v < TB_NVARIANT; v++) {
        const tb_compare_variant *cv = &c->v[v];
        char t[32];
        fprintf(f, "<tr%s><td class=\"t\">%s</td>", v == c->best ? " class=\"best\"" : "", tb_variant_name(v));
        if (!cv->present) { fputs("<td colspan=\"3\">absent</td><td class=\"t msg\">", f); rp_esc(f, cv->note); fputs("</td></tr>\n", f); continue; }
        double e[3] = {cv->rms_radius_rel, cv->rms_period_rel, cv->rms_rel};
        for (int k = 0; k < 3; k++) rp_td_num(f, e[k], tb_fmt_value(t, sizeof t, 100 * e[k], 2, "%"));
        for (int k = 0; k < 3; k++)
            if (c->v[c->best >= 0 ? c->best : 0].sweep_n[k] > 1)
                rp_td_num(f, cv->sweep_rms_rel[k], tb_fmt_value(t, sizeof t, 100 * cv->sweep_rms_rel[k], 2, "%"));
        fputs("<td class=\"t msg\">", f);
        rp_esc(f, cv->note);
        fputs("</td></tr>\n", f);
    }
    fputs("</tbody></table>\n", f);
}

// Figures against the factors that vary; the forward figures when there are forward trials.
static void compare_figures(rp_page *pg, const char *cdir)
{
    static const char *const FIGS[] = {"radius_bias", "period_bias", "radius_amp", "period_amp", "radius_freq", "period_freq"};
    const tb_compare *c = &pg->c;
    const tb_compare_variant *ref = &c->v[c->best >= 0 ? c->best : 0];
    fputs("<div>\n", pg->f);
    char p[4400];
    for (int k = 0; k < 6; k++) {
        if (ref->sweep_n[k / 2] < 2) continue; // one value of the factor: nothing to plot against
        snprintf(p, sizeof p, "%s/%s.svg", cdir, FIGS[k]);
        rp_inline_svg_file(pg, p, "fig");
    }
    static const char *const FW[] = {"forward_path", "forward_err"};
    for (int k = 0; k < 2 && c->nfw; k++) {
        snprintf(p, sizeof p, "%s/%s.svg", cdir, FW[k]);
        rp_inline_svg_file(pg, p, "fig");
    }
    fputs("</div>\n", pg->f);
}

static void forward_table(FILE *f, const tb_compare *c)
{
    if (!c->nfw) return;
    fputs("<h3>Forward swimming from rest (Fig 11)</h3><table class=\"sortable\"><thead><tr><th class=\"t\">trial</th>"
          "<th>duration</th>", f);
    for (int v = 0; v < TB_NVARIANT; v++) if (c->v[v].present) fprintf(f, "<th>%s RMS error</th>", tb_variant_name(v));
    fputs("</tr></thead><tbody>\n", f);
    for (size_t k = 0; k < c->nfw; k++) {
        const tb_forward_cmp *fw = &c->fw[k];
        char t[64];
        fputs("<tr><td class=\"t\">", f);
        rp_esc(f, fw->trial);
        fputs("</td>", f);
        double d = fw->n ? fw->t[fw->n - 1] : NAN;
        rp_td_num(f, d, tb_fmt_value(t, sizeof t, d, 3, "s"));
        for (int v = 0; v < TB_NVARIANT; v++) if (c->v[v].present) rp_td_num(f, fw->rms_m[v], tb_fmt_length(t, sizeof t, fw->rms_m[v], NAN));
        fputs("</tr>\n", f);
    }
    fputs("</tbody></table>\n", f);
}

// One row per pattern with a measured radius: measured values and each variant's relative error.
static void pattern_errors(const rp_page *pg, FILE *f, const tb_compare *c)
{
    int first = -1;
    for (int v = 0; v < TB_NVARIANT && first < 0; v++) if (c->v[v].present) first = v;
    if (first < 0) return;
    fputs("<h3>Errors per pattern</h3><table class=\"sortable\"><thead><tr><th>bias (&deg;)</th><th>amp. (&deg;)</th>"
          "<th>freq. (Hz)</th><th>radius</th><th>period</th>", f);
    for (int v = 0; v < TB_NVARIANT; v++) if (c->v[v].present) fprintf(f, "<th>%s radius / period error</th>", tb_variant_name(v));
    fputs("</tr></thead><tbody>\n", f);
    for (size_t i = 0; i < c->v[first].n; i++) {
        const tb_compare_row *q = &c->v[first].rows[i];
        if (!isfinite(q->radius_m)) continue;
        char t[64], u[64];
        fputs("<tr>", f);
        rp_td_num(f, q->bias_deg, rp_setting(t, sizeof t, q->bias_deg));
        rp_td_num(f, q->amp_deg, rp_setting(t, sizeof t, q->amp_deg));
        rp_td_num(f, q->freq_hz, rp_setting(t, sizeof t, q->freq_hz));
        double rse, pse;
        pattern_se(pg, q, &rse, &pse);
        rp_td_num(f, q->radius_m, tb_fmt_length(t, sizeof t, q->radius_m, rse));
        rp_td_num(f, q->period_s, tb_fmt_value_se(t, sizeof t, q->period_s, pse, "s"));
        for (int v = 0; v < TB_NVARIANT; v++) {
            if (!c->v[v].present || i >= c->v[v].n) continue;
            const tb_compare_row *m = &c->v[v].rows[i];
            char cell[160];
            snprintf(cell, sizeof cell, "%s / %s", tb_fmt_pct(t, sizeof t, 100 * m->radius_rel), tb_fmt_pct(u, sizeof u, 100 * m->period_rel));
            rp_td_num(f, fabs(m->radius_rel), cell);
        }
        fputs("</tr>\n", f);
    }
    fputs("</tbody></table>\n", f);
}

void rp_section_compare(rp_page *pg)
{
    FILE *f = pg->f;
    const tb_compare *c = &pg->c;
    if (no_steady_turn(pg) || (pg->have_c && c->sw.ref_row < 0)) {
        fprintf(f, "<p>%s, so the paper's variants (with the paper's robot and coefficients) are not compared with "
                   "them; the fitted base model above is compared with whole tracks instead.</p>\n", NO_STEADY);
        return;
    }
    if (!pg->have_c) { fputs("<p>No comparison: ", f); rp_esc(f, pg->cmp_err); fputs(".</p>\n", f); return; }
    fprintf(f, "<p>Reference pattern: bias %g&deg;, amplitude %g&deg;, %g Hz. Errors are RMS relative errors of the "
               "model against the measured radius and period.</p>\n", c->sw.ref_bias_deg, c->sw.ref_amp_deg, c->sw.ref_freq_hz);
    if (c->best_forward >= 0)
        fprintf(f, "<p>Closest to the forward trials (mean RMS position error): <b>%s</b>.</p>\n", tb_variant_name(c->best_forward));
    variants_table(f, c);
    char cdir[4300];
    snprintf(cdir, sizeof cdir, "%s/compare", pg->outdir);
    compare_figures(pg, cdir);
    forward_table(f, c);
    pattern_errors(pg, f, c);
    fputs(SE_NOTE, f);
}

static void fit_rows(FILE *f, const char *what, const char *const *names, const char *const *units, const tb_fit_result *r)
{
    for (int i = 0; i < r->nparam; i++) {
        char t[96];
        fputs("<tr><td class=\"t\">", f);
        rp_esc(f, what);
        fprintf(f, "</td><td class=\"t\">%s</td>", names[i]);
        rp_td_num(f, r->value[i], tb_fmt_value_se(t, sizeof t, r->value[i], r->se[i], units[i]));
        fputs("</tr>\n", f);
    }
}

static void law_rows(FILE *f, const char *what, const tb_adapt_law *l)
{
    static const char *const N[4] = {"C'<sub>D0</sub>", "C'<sub>D1</sub>", "K'<sub>D0</sub>", "K'<sub>D1</sub>"};
    static const char *const U[4] = {"", "1/rad\xc2\xb2", "kg m\xc2\xb2", "kg m\xc2\xb2/rad"};
    tb_fit_result r;
    memset(&r, 0, sizeof r);
    double v[4] = {l->cd0, l->cd1, l->kd0_kgm2, l->kd1_kgm2}, s[4] = {l->cd0_se, l->cd1_se, l->kd0_se_kgm2, l->kd1_se_kgm2};
    r.nparam = 4;
    for (int i = 0; i < 4; i++) { r.value[i] = v[i]; r.se[i] = s[i]; }
    fit_rows(f, what, N, U, &r);
}

// Sec 4.1's law from the bias sweep (lift 20, C_Lbeta fixed at Sec 3.2's value).
static void identify_law(FILE *f, const rp_page *pg, const tb_robot *rb)
{
    const tb_summary *s = &pg->s;
    tb_target_steady t[32];
    int n = 0;
    for (size_t i = 0; i < s->n && n < 32; i++) {
        const tb_summary_row *q = &s->rows[i];
        if ((tb_sweeps_of(&pg->c.sw, q->bias_deg, q->amp_deg, q->freq_hz) & TB_IN_SWEEP_BIAS) && isfinite(q->radius_m) &&
            isfinite(q->period_s) && q->bias_deg != 0)
            t[n++] = tb_target_from_summary(q);
    }
    tb_adapt_row tab[32];
    tb_adapt_law law;
    tb_robot r2;
    if (n >= 2 && tb_identify_adapt(rb, TB_LIFT_BETA, t, (size_t)n, tab, &law, &r2) == TB_OK)
        law_rows(f, "Sec 4.1 law (29)-(30) from the bias sweep, C_Lbeta fixed", &law);
    else
        fprintf(f, "<tr><td class=\"t\" colspan=\"3\">Sec 4.1: not identified (%d usable biases; it needs 2)</td></tr>\n", n);
    tb_clear_error();
}

// Sec 3.2 fits as many coefficients as there are measurements: no residual
// is left to give an SE. It comes instead from the measurements' own SEs:
// each coefficient refitted with the radius, then the period, one SE higher;
// the two shifts (independent errors) added in quadrature. Returns whether
// the SEs were made so.
static bool reference_se(const rp_page *pg, const tb_target_steady *ref, tb_fit_result *r)
{
    if (r->dof > 0) return false;
    const tb_summary_row *q = &pg->s.rows[pg->c.sw.ref_row];
    double sq = sqrt(q->n > 0 ? q->n : 1);
    double rse = q->radius_se_m > 0 ? q->radius_se_m : q->radius_sd_m / sq, pse = q->period_se_s > 0 ? q->period_se_s : q->period_sd_s / sq;
    if (!(rse > 0) || !(pse > 0)) return false;
    double var[TB_FIT_MAX_PARAM] = {0};
    for (int m = 0; m < 2; m++) {
        tb_target_steady t = *ref;
        if (m == 0) t.radius_m += rse;
        else t.period_s += pse;
        tb_fit_result r2;
        tb_robot rb;
        if (tb_identify_reference(&pg->o->compare.robot, TB_LIFT_BETA, &t, &r2, &rb) != TB_OK || r2.nparam != r->nparam) {
            tb_clear_error();
            return false;
        }
        for (int k = 0; k < r->nparam; k++) var[k] += (r2.value[k] - r->value[k]) * (r2.value[k] - r->value[k]);
    }
    for (int k = 0; k < r->nparam; k++) r->se[k] = sqrt(var[k]);
    return true;
}

void rp_section_identify(rp_page *pg)
{
    FILE *f = pg->f;
    if (!steady(pg)) {
        fprintf(f, "<p>%s, so the paper's identification (Secs 3.2, 4.1, 4.2) cannot be made%s.</p>\n",
                no_steady_turn(pg) || pg->have_c ? NO_STEADY : "There is no comparison",
                pg->have_disc ? "; the coefficients fitted to whole tracks are under Findings" : "");
        return;
    }
    if (!pg->o->identify) { fputs("<p>Identification skipped (--no-identify).</p>\n", f); return; }
    const tb_compare *c = &pg->c;
    fputs("<table><thead><tr><th class=\"t\">step</th><th class=\"t\">parameter</th><th>estimate &plusmn; SE</th></tr>"
          "</thead><tbody>\n", f);
    tb_target_steady ref = tb_target_from_summary(&pg->s.rows[c->sw.ref_row]);
    tb_fit_result r;
    tb_robot rb;
    if (tb_identify_reference(&pg->o->compare.robot, TB_LIFT_BETA, &ref, &r, &rb) == TB_OK) {
        static const char *const N[3] = {"C<sub>D</sub>", "K<sub>D</sub>", "C<sub>L&beta;</sub>"};
        static const char *const U[3] = {"", "kg m\xc2\xb2", "1/rad"};
        bool exact = reference_se(pg, &ref, &r);
        fit_rows(f, exact ? "Sec 3.2 at the reference pattern (lift 20), SE from the measured radius and period"
                          : "Sec 3.2 at the reference pattern (lift 20)", N, U, &r);
        identify_law(f, pg, &rb);
    } else {
        fputs("<tr><td class=\"t\" colspan=\"3\">Sec 3.2 identification failed: ", f);
        rp_esc(f, tb_last_error());
        fputs("</td></tr>\n", f);
        tb_clear_error();
    }
    if (c->v[TB_VAR_ADAPTED_BIAS].present && c->nbias_table) law_rows(f, "Sec 4.2 law with lift (31) (adapted_bias)", &c->bias_law);
    fputs("</tbody></table>\n", f);
}
