// The report's discovery parts: the finding on the first screen (effect and
// held-out gain, extension steps, fitted base model, identifiability,
// yardstick), the per-trial track fits and the details (candidates, plots).
// Every field beyond formats.md's core is optional: shown when present.
#include <dirent.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "plot.h"
#include "report_sections.h"
#include "tailbeat/effect.h"
#include "tailbeat/fmt.h"
#include "tailbeat/terms.h"

#define J(v, k) tb_jv_get((v), (k))

// Unit of an effect or term parameter (formats.md, "Effect parameters").
static const char *param_unit(const char *name, const char *equation)
{
    static const char *const U[][2] = {{"vx", "m/s"}, {"vy", "m/s"}, {"tau", "s"}, {"delta", "rad"}, {"cd1", "1/rad\xc2\xb2"},
                                       {"kd1", "kg m\xc2\xb2/rad"}, {"b", "N s/m"}, {"lag", "rad"}, {"gain", ""},
                                       {"scale", ""}};
    if (strcmp(name, "coef") == 0) return equation && strcmp(equation, "yaw") == 0 ? "N m" : "N";
    for (size_t k = 0; k < sizeof U / sizeof U[0]; k++)
        if (strcmp(name, U[k][0]) == 0) return U[k][1];
    return "";
}

// "gain 1.87 ± 0.19, lag 1.09 ± 0.17 rad" from a params object and its SEs.
static void params_text(char *buf, size_t cap, const tb_jv *params, const tb_jv *se, const char *equation)
{
    buf[0] = '\0';
    for (int i = 0; params && params->type == TB_JV_OBJ && i < params->n; i++) {
        char v[96];
        const char *name = params->keys[i], *unit = param_unit(name, equation);
        double x = tb_jv_num(&params->items[i]), s = tb_jv_num(J(se, name));
        if (strcmp(unit, "m/s") == 0) { tb_fmt_length(v, sizeof v, x, s); strncat(v, "/s", sizeof v - strlen(v) - 1); }
        else tb_fmt_value_se(v, sizeof v, x, s, unit);
        size_t n = strlen(buf);
        snprintf(buf + n, cap - n, "%s%s %s", i ? ", " : "", strcmp(name, "coef") == 0 ? "coefficient" : name, v);
    }
}

static const char *effect_meaning(const char *e)
{
    static const char *const M[][2] = {
        {"current", "a uniform water current"}, {"servo_lag", "a lag of the tail servo"},
        {"bias_offset", "an offset of the servo's zero"}, {"aoa_drag", "drag that grows with the bias (29)-(30)"},
        {"linear_drag", "extra linear surge damping"},
        {"tail_flex", "tail strokes stronger or later than a rigid servo-driven plate"},
        {"timebase", "a clock-rate error of the recording"}};
    for (size_t k = 0; k < sizeof M / sizeof M[0]; k++)
        if (strcmp(e, M[k][0]) == 0) return M[k][1];
    return "";
}

static void step_name(char *buf, size_t cap, const tb_jv *s)
{
    const char *kind = tb_jv_str(J(s, "kind")), *eq = tb_jv_str(J(s, "equation")), *term = tb_jv_str(J(s, "term"));
    const char *effect = tb_jv_str(J(s, "effect"));
    const char *coef = tb_jv_str(J(s, "coefficient")), *factor = tb_jv_str(J(s, "factor"));
    if (kind && strcmp(kind, "term") == 0) snprintf(buf, cap, "the %s term %s", eq ? eq : "?", term ? term : "?");
    else if (kind && strcmp(kind, "law") == 0)
        snprintf(buf, cap, "the law %s = c0 + c1 %s", coef ? coef : "?", factor ? factor : "?");
    else snprintf(buf, cap, "%s", effect ? effect : "?");
}

// The discovery's headline: the named effect (or the steps of the extended
// model), its parameters, the held-out gain.
static void headline(rp_page *pg)
{
    FILE *f = pg->f;
    const tb_jv *d = &pg->disc, *gain = J(d, "gain"), *ext = J(d, "extension");
    const char *effect = tb_jv_str(J(d, "effect"));
    char before[64], after[64], pct[32], pars[512];
    tb_fmt_length(before, sizeof before, tb_jv_num(J(gain, "heldout_rms_before")), NAN);
    tb_fmt_length(after, sizeof after, tb_jv_num(J(gain, "heldout_rms_after")), NAN);
    tb_fmt_pct(pct, sizeof pct, -tb_jv_num(J(gain, "reduction_pct")));
    params_text(pars, sizeof pars, J(d, "params"), J(d, "params_se"), NULL);
    bool named = effect && strcmp(effect, "none") != 0;
    if (ext && ext->type == TB_JV_ARR && (ext->n > 1 || (ext->n == 1 && !named))) {
        const tb_jv *last = &ext->items[ext->n - 1];
        char a2[64], p2[32], nm[256];
        fputs("<p><b>Discovery: ", f);
        for (int k = 0; k < ext->n; k++) {
            step_name(nm, sizeof nm, &ext->items[k]);
            fputs(k == 0 ? "" : k == ext->n - 1 ? ", then " : ", ", f);
            rp_esc(f, nm);
        }
        fprintf(f, "</b>: the extended model's held-out error goes from <b>%s</b> to <b>%s</b> (%s).", before,
                tb_fmt_length(a2, sizeof a2, tb_jv_num(J(last, "heldout_rms_m")), NAN),
                tb_fmt_pct(p2, sizeof p2, -tb_jv_num(J(last, "reduction_pct"))));
        if (named && ext->n > 1) {
            step_name(nm, sizeof nm, &ext->items[0]);
            fputs(" The leading step alone (", f);
            rp_esc(f, nm);
            fprintf(f, "%s", pars[0] ? "; " : "");
            rp_esc(f, pars);
            fprintf(f, ") takes it to %s (%s).", after, pct);
        }
        fputs("</p>\n", f);
    } else if (named) {
        fputs("<p><b>Discovery: ", f);
        rp_esc(f, effect);
        fputs("</b> (", f);
        rp_esc(f, effect_meaning(effect));
        fputs(pars[0] ? "; " : "", f);
        rp_esc(f, pars);
        fprintf(f, ") lowers the held-out error from <b>%s</b> to <b>%s</b> (%s).</p>\n", before, after, pct);
    } else {
        fprintf(f, "<p><b>Discovery: no effect named.</b> No candidate both passes the significance test and lowers the "
                   "held-out error from %s; the fitted base model stands.</p>\n", before);
    }
    const char *metric = tb_jv_str(J(gain, "metric"));
    if (metric) { fputs("<p class=\"note\">Held-out error: ", f); rp_esc(f, metric); fputs(".</p>\n", f); }
}

// The extended model step by step (formats.md "Extension of the model").
// The extended model: the body equations (5)-(7) with the fitted terms, and
// the listed effects in words with their parameters.
static void extended_equations(FILE *f, const tb_jv *ext)
{
    tb_term terms[TB_MAX_TERMS];
    double se[TB_MAX_TERMS];
    int n = 0;
    bool eqs[3] = {false, false, false};
    fputs("<p>The extended model:</p>\n<ul class=\"eqs\">\n", f);
    for (int k = 0; k < ext->n && n < TB_MAX_TERMS; k++) {
        const tb_jv *s = &ext->items[k];
        const char *kind = tb_jv_str(J(s, "kind")), *eq = tb_jv_str(J(s, "equation")), *term = tb_jv_str(J(s, "term"));
        tb_equation e;
        if (!kind || strcmp(kind, "term") != 0 || !eq || !term || tb_equation_parse(eq, &e) ||
            tb_term_parse_expr(e, term, &terms[n]))
            continue;
        terms[n].coef = tb_jv_num(J(J(s, "params"), "coef"));
        se[n++] = tb_jv_num(J(J(s, "params_se"), "coef"));
        eqs[e] = true;
    }
    for (int q = 0; q < 3; q++) {
        if (!eqs[q]) continue;
        char line[1024];
        fputs("<li><code>", f);
        rp_esc(f, tb_term_equation((tb_equation)q, terms, se, n, line, sizeof line));
        fputs("</code></li>\n", f);
    }
    for (int k = 0; k < ext->n; k++) {
        const tb_jv *s = &ext->items[k];
        const char *kind = tb_jv_str(J(s, "kind")), *name = tb_jv_str(J(s, "effect"));
        if (kind && strcmp(kind, "law") == 0) {
            const char *co = tb_jv_str(J(s, "coefficient")), *fa = tb_jv_str(J(s, "factor")), *me = tb_jv_str(J(s, "meaning"));
            char v[96];
            tb_fmt_value_se(v, sizeof v, tb_jv_num(J(J(s, "params"), "c1")), tb_jv_num(J(J(s, "params_se"), "c1")), NULL);
            fputs("<li>with <code>", f);
            rp_esc(f, co ? co : "?");
            fputs(" = c0 + c1 ", f);
            rp_esc(f, fa ? fa : "?");
            fputs("</code>, c1 = ", f);
            rp_esc(f, v);
            if (me) { fputs(": ", f); rp_esc(f, me); }
            fputs("</li>\n", f);
            continue;
        }
        tb_effect_id e;
        if (!kind || strcmp(kind, "effect") != 0 || !name || tb_effect_parse(name, &e)) continue;
        double v[TB_EFFECT_MAX_PARAMS], sv[TB_EFFECT_MAX_PARAMS];
        for (int i = 0; i < tb_effect_nparams(e); i++) {
            v[i] = tb_jv_num(J(J(s, "params"), tb_effect_param_name(e, i)));
            sv[i] = tb_jv_num(J(J(s, "params_se"), tb_effect_param_name(e, i)));
        }
        char words[512];
        fputs("<li>with ", f);
        rp_esc(f, tb_effect_words(e, v, sv, words, sizeof words));
        fputs("</li>\n", f);
    }
    fputs("</ul>\n", f);
}

static void extension_table(rp_page *pg)
{
    FILE *f = pg->f;
    const tb_jv *ext = J(&pg->disc, "extension");
    if (!ext || ext->type != TB_JV_ARR) return;
    if (ext->n == 0) { fputs("<p>No extension step is supported by the data: the model is not extended.</p>\n", f); return; }
    fputs("<table><thead><tr><th>step</th><th class=\"t\">added</th><th class=\"t\">parameters</th><th>held-out error</th>"
          "<th>change vs base</th><th>stability</th><th class=\"t\">meaning</th></tr></thead><tbody>\n", f);
    for (int k = 0; k < ext->n; k++) {
        const tb_jv *s = &ext->items[k];
        const char *kind = tb_jv_str(J(s, "kind")), *eq = tb_jv_str(J(s, "equation"));
        char what[256], pars[512], v[64];
        if (kind && strcmp(kind, "term") == 0)
            snprintf(what, sizeof what, "term %s in the %s equation", tb_jv_str(J(s, "term")) ? tb_jv_str(J(s, "term")) : "?",
                     eq ? eq : "?");
        else if (kind && strcmp(kind, "law") == 0)
            snprintf(what, sizeof what, "law %s = c0 + c1 %s",
                     tb_jv_str(J(s, "coefficient")) ? tb_jv_str(J(s, "coefficient")) : "?",
                     tb_jv_str(J(s, "factor")) ? tb_jv_str(J(s, "factor")) : "?");
        else snprintf(what, sizeof what, "effect %s", tb_jv_str(J(s, "effect")) ? tb_jv_str(J(s, "effect")) : "?");
        params_text(pars, sizeof pars, J(s, "params"), J(s, "params_se"), eq);
        fprintf(f, "<tr><td>%d</td><td class=\"t\">", k + 1);
        rp_esc(f, what);
        // A step the data cannot rank against others is its set.
        const tb_jv *cs = J(s, "confidence_set");
        int others = 0;
        for (int q = 0; cs && cs->type == TB_JV_ARR && cs->n > 1 && q < cs->n; q++) {
            const tb_jv *t = J(&cs->items[q], "taken");
            if (t && t->type == TB_JV_BOOL && t->b) continue;
            fputs(others++ ? ", " : "<br><span class=\"note\">or, within the noise: ", f);
            rp_esc(f, tb_jv_str(J(&cs->items[q], "step")) ? tb_jv_str(J(&cs->items[q], "step")) : "?");
        }
        if (others) fputs("</span>", f);
        fputs("</td><td class=\"t\">", f);
        rp_esc(f, pars);
        fputs("</td>", f);
        double h = tb_jv_num(J(s, "heldout_rms_m")), r = tb_jv_num(J(s, "reduction_pct")), st = tb_jv_num(J(s, "stability"));
        rp_td_num(f, h, tb_fmt_length(v, sizeof v, h, NAN));
        rp_td_num(f, -r, tb_fmt_pct(v, sizeof v, -r));
        rp_td_num(f, st, tb_fmt_value(v, sizeof v, 100 * st, 2, "%"));
        const char *meaning = tb_jv_str(J(s, "meaning")), *eff = tb_jv_str(J(s, "effect"));
        fputs("<td class=\"msg\">", f); // a term's meaning is a sentence: it wraps
        rp_esc(f, meaning ? meaning : eff ? effect_meaning(eff) : "");
        fputs("</td></tr>\n", f);
    }
    fputs("</tbody></table>\n<p class=\"note\">Stability: the share of resampled fits (for example leaving one pattern "
          "out) that select the step (a dash: not computed).", f);
    if (J(&ext->items[0], "params_se_given_body"))
        fputs(" The parameters' SEs count the identified body's uncertainty (the fits hold the body: with it taken as "
              "exact, their SEs are the JSON's params_se_given_body).", f);
    fputs("</p>\n", f);
    extended_equations(f, ext);
    const tb_jv *ls = J(&pg->disc, "leading_stable");
    if (ls && ls->type == TB_JV_BOOL) {
        fprintf(f, "<p>The leading step is %s across subsets of the trials.", ls->b ? "the same" : "<b>not</b> the same");
        const tb_jv *by = J(&pg->disc, "leading_by_subset");
        for (int k = 0; by && by->type == TB_JV_ARR && k < by->n; k++) {
            fputs(k ? "; " : " By subset: ", f);
            const tb_jv *a = &by->items[k], *w = J(a, "whole_leader");
            char v[64];
            rp_esc(f, tb_jv_str(J(a, "subset")));
            fputs(": ", f);
            rp_esc(f, tb_jv_str(J(a, "effect")));
            const tb_jv *g = J(a, "reduction_pct");
            if (g && g->type == TB_JV_NUM) fprintf(f, " (%s)", tb_fmt_value(v, sizeof v, g->num, 2, "%"));
            if (!w || !tb_jv_str(J(w, "step"))) continue;
            // By how much the subset would name the whole set's leading step.
            const tb_jv *wg = J(w, "reduction_pct"), *wp = J(w, "passes");
            fputs(", where ", f);
            rp_esc(f, tb_jv_str(J(w, "step")));
            fputs(wp && wp->type == TB_JV_BOOL && wp->b ? " passes too" : " does not pass", f);
            if (wg && wg->type == TB_JV_NUM) fprintf(f, " with %s", tb_fmt_value(v, sizeof v, wg->num, 2, "%"));
        }
        fputs("</p>\n", f);
    }
}

static const char *const BASE_NAMES[][3] = {{"cd", "C<sub>D</sub>", ""},
                                            {"kd", "K<sub>D</sub>", "kg m\xc2\xb2"},
                                            {"cl_beta", "C<sub>L&beta;</sub>", "1/rad"},
                                            {"tail_depth", "tail depth d", "m"}};

// Identifiability of one parameter (dreal's block), or NULL.
static const tb_jv *ident_param(const rp_page *pg, const char *name)
{
    const tb_jv *ps = J(J(&pg->disc, "identifiability"), "parameters");
    for (int k = 0; ps && ps->type == TB_JV_ARR && k < ps->n; k++) {
        const char *n = tb_jv_str(J(&ps->items[k], "name"));
        if (n && strcmp(n, name) == 0) return &ps->items[k];
    }
    return NULL;
}

// The fitted base model: coefficients with SEs, and how well each is determined.
static void base_model_table(rp_page *pg)
{
    FILE *f = pg->f;
    const tb_jv *bm = J(&pg->disc, "base_model"), *co = J(bm, "coefficients"), *se = J(co, "se");
    if (!co || co->type != TB_JV_OBJ) return;
    fputs("<p><b>Fitted base model</b>", f);
    const char *desc = tb_jv_str(J(bm, "description"));
    if (desc) { fputs(" (", f); rp_esc(f, desc); fputs(")", f); }
    fputs(":</p>\n<table><thead><tr><th class=\"t\">coefficient</th><th>estimate &plusmn; SE</th><th>relative SE</th>"
          "<th class=\"t\">determined</th></tr></thead><tbody>\n", f);
    for (int i = 0; i < co->n; i++) {
        const char *key = co->keys[i], *label = key, *unit = "";
        if (strcmp(key, "se") == 0) continue;
        for (size_t k = 0; k < sizeof BASE_NAMES / sizeof BASE_NAMES[0]; k++)
            if (strcmp(key, BASE_NAMES[k][0]) == 0) { label = BASE_NAMES[k][1]; unit = BASE_NAMES[k][2]; }
        double v = tb_jv_num(&co->items[i]), s = tb_jv_num(J(se, key)), rel = fabs(s / v);
        char a[96], b[32];
        fprintf(f, "<tr><td class=\"t\">%s</td>", label); // label is markup from the table above
        if (strcmp(unit, "m") == 0) tb_fmt_length(a, sizeof a, v, s);
        else tb_fmt_value_se(a, sizeof a, v, s, unit);
        rp_td_num(f, v, a);
        rp_td_num(f, rel, isfinite(rel) && s > 0 ? tb_fmt_value(b, sizeof b, 100 * rel, 2, "%") : "\xe2\x80\x93");
        const tb_jv *id = ident_param(pg, key);
        fputs("<td class=\"t\">", f);
        if (s == 0 && !id) fputs("fixed (not fitted)", f);
        else if (id) {
            fputs(tb_jv_true(J(id, "determined")) ? "yes" : "<span class=\"warn\">no</span>", f);
            const char *tr = tb_jv_str(J(id, "treatment"));
            if (tr) { fputs(" (", f); rp_esc(f, tr); fputs(")", f); }
        } else {
            fputs(!isfinite(rel) ? "\xe2\x80\x93" : rel < 0.5 ? "yes" : "<span class=\"warn\">poorly (SE &gt; 50 %)</span>", f);
        }
        fputs("</td></tr>\n", f);
    }
    fputs("</tbody></table>\n", f);
    const char *sum = tb_jv_str(J(J(&pg->disc, "identifiability"), "summary"));
    if (sum) { fputs("<p>Identifiability: ", f); rp_esc(f, sum); fputs("</p>\n", f); }
}

// The forecast score beside the held-out one (docs/formats.md "Forecast score").
static void forecast_para(rp_page *pg)
{
    FILE *f = pg->f;
    const tb_jv *fc = J(J(&pg->disc, "gain"), "forecast");
    double from = tb_jv_num(J(fc, "from_s"));
    if (!fc || fc->type != TB_JV_OBJ || !(from > 0)) return;
    char b[64], a[64], e[64], k[64];
    tb_fmt_length(b, sizeof b, tb_jv_num(J(fc, "rms_before")), NAN);
    tb_fmt_length(a, sizeof a, tb_jv_num(J(fc, "rms_after")), NAN);
    tb_fmt_length(e, sizeof e, tb_jv_num(J(fc, "edmd")), NAN);
    tb_fmt_length(k, sizeof k, tb_jv_num(J(fc, "kinematic")), NAN);
    const char *dec = tb_jv_str(J(fc, "decides"));
    fprintf(f, "<p><b>Forecast</b> (each held-out trial's nuisances and pose fitted on its first %.3g s only, the rest "
               "predicted): base model %s, extended model %s; EDMD yardstick %s, kinematic curve %s. ",
            from, b, a, e, k);
    if (dec && strcmp(dec, "forecast") == 0) fputs("The held-out test uses this score: the trials start in motion.", f);
    else if (dec && strcmp(dec, "mixed") == 0) fputs("The held-out test uses it for the trials that start in motion.", f);
    else fputs("The held-out test uses the whole-trial score: the trials start from rest.", f);
    fputs("</p>\n", f);
}

// The data-driven yardstick (EDMD), the nuisances and the robust loss.
static void yardstick_etc(rp_page *pg)
{
    FILE *f = pg->f;
    const tb_jv *y = J(&pg->disc, "yardstick"), *nu = J(&pg->disc, "nuisances"), *rb = J(&pg->disc, "robust");
    if (y && y->type == TB_JV_OBJ) {
        char h[64], t[64];
        tb_fmt_length(h, sizeof h, tb_jv_num(J(y, "heldout_rms_m")), NAN);
        tb_fmt_length(t, sizeof t, tb_jv_num(J(y, "train_rms_m")), NAN);
        fputs("<p><b>Data-driven yardstick</b> (", f);
        rp_esc(f, tb_jv_str(J(y, "method")) ? tb_jv_str(J(y, "method")) : "model-free fit");
        double ls = tb_jv_num(J(y, "lifted_states"));
        if (isfinite(ls)) fprintf(f, ", %.0f lifted states", ls);
        fprintf(f, "): held-out error %s (training %s). ", h, t);
        rp_esc(f, tb_jv_str(J(y, "description")));
        fputs("</p>\n", f);
    }
    forecast_para(pg);
    if (nu && nu->type == TB_JV_OBJ) {
        fputs("<p>Nuisances per trial: tail-beat phase ", f);
        rp_esc(f, tb_jv_str(J(nu, "phase")) ? tb_jv_str(J(nu, "phase")) : "?");
        fputs(", initial state ", f);
        rp_esc(f, tb_jv_str(J(nu, "initial_state")) ? tb_jv_str(J(nu, "initial_state")) : "?");
        fputs(".</p>\n", f);
    }
    if (rb && rb->type == TB_JV_OBJ) {
        double n = tb_jv_num(J(rb, "discounted_samples")), N = tb_jv_num(J(rb, "samples"));
        fputs("<p>Loss: ", f);
        rp_esc(f, tb_jv_str(J(rb, "loss")) ? tb_jv_str(J(rb, "loss")) : "?");
        if (isfinite(n) && N > 0) fprintf(f, " (%.0f of %.0f samples discounted as glitches)", n, N);
        fputs(".</p>\n", f);
    }
}

void rp_findings_discovery(rp_page *pg)
{
    if (!pg->have_disc) {
        fputs("<p>Discovery: not shown (", pg->f);
        rp_esc(pg->f, pg->disc_err);
        fputs(").</p>\n", pg->f);
        return;
    }
    headline(pg);
    extension_table(pg);
    base_model_table(pg);
    yardstick_etc(pg);
}

static int cmp_name(const void *a, const void *b)
{
    const char *x = *(char *const *)a, *y = *(char *const *)b;
    size_t lx = strlen(x), ly = strlen(y); // track_2 before track_10
    return lx != ly ? (lx < ly ? -1 : 1) : strcmp(x, y);
}

// The SVG files of the discovery's plot folder, sorted (caller frees).
static int plot_files(const rp_page *pg, char **names, int cap)
{
    char dir[4400];
    snprintf(dir, sizeof dir, "%s/discover", pg->outdir);
    DIR *d = opendir(dir);
    if (!d) return 0;
    int n = 0;
    struct dirent *e;
    while ((e = readdir(d)) && n < cap) {
        size_t len = strlen(e->d_name);
        if (len > 4 && strcmp(e->d_name + len - 4, ".svg") == 0) names[n++] = strdup(e->d_name);
    }
    closedir(d);
    qsort(names, (size_t)n, sizeof names[0], cmp_name);
    return n;
}

// Held-out and fitted error of each trial against one factor of the design.
static void error_vs_factor(rp_page *pg, int col, const char *xlabel)
{
    int n = pg->tr.n;
    double *x = calloc((size_t)(3 * n + 1), sizeof *x), *yb = x + n, *ye = yb + n;
    if (!x) return;
    int m = 0;
    for (int i = 0; i < n; i++) {
        double b = rp_disc_trial_num(pg, rp_cell(pg, i, RT_TRIAL), "rms_base_m");
        if (!isfinite(b)) continue;
        x[m] = rp_cell_num(pg, i, col);
        yb[m] = 1000 * b;
        ye[m++] = 1000 * rp_disc_trial_num(pg, rp_cell(pg, i, RT_TRIAL), "rms_best_m");
    }
    const char *effect = tb_jv_str(J(&pg->disc, "effect"));
    tb_plot p = tb_plot_default();
    p.width = 380;
    p.height = 260;
    p.xlabel = xlabel;
    p.ylabel = "RMS position error (mm)";
    tb_plot_add(&p, TB_PLOT_POINTS, x, yb, (size_t)m, "base model", "#d62728");
    if (effect && strcmp(effect, "none") != 0) tb_plot_add(&p, TB_PLOT_POINTS, x, ye, (size_t)m, effect, "#2ca02c");
    rp_inline_plot(pg, &p, NULL);
    free(x);
}

// Appends the trial a track plot is of (its title "Trial ID: ...") to ids.
static void track_trial(const char *svg, char *ids, size_t cap, int k)
{
    const char *s = strstr(svg, ">Trial "), *e = s ? strchr(s, ':') : NULL;
    if (!s || !e || e - s > 200) return;
    size_t n = strlen(ids);
    snprintf(ids + n, cap - n, "%s%.*s", k ? ", " : "", (int)(e - s - 7), s + 7);
}

void rp_section_tracks(rp_page *pg)
{
    FILE *f = pg->f;
    fputs("<h2>Per-trial track fits</h2>\n", f);
    if (!pg->have_disc) { fputs("<p>No track fits: discovery was not run on this batch.</p>\n", f); return; }
    char *names[128], ids[1024] = "";
    int n = plot_files(pg, names, 128), shown = 0;
    fputs("<div class=\"grid\">", f);
    for (int i = 0; i < n; i++) {
        if (strncmp(names[i], "track_", 6) == 0) {
            char path[4700];
            snprintf(path, sizeof path, "%s/discover/%s", pg->outdir, names[i]);
            char *svg = rp_slurp(path, NULL);
            if (svg) {
                track_trial(svg, ids, sizeof ids, shown);
                fputs("<figure class=\"track\">", f);
                rp_inline_svg(pg, svg);
                fputs("</figure>\n", f);
                shown++;
                free(svg);
            }
        }
        free(names[i]);
    }
    fputs("</div>\n", f);
    const tb_jv *tr = J(&pg->disc, "trials");
    int nfit = tr && tr->type == TB_JV_ARR ? tr->n : 0;
    if (shown) {
        fputs("<p class=\"note\">Measured track (grey), fitted base model (red) and the extended model (green), each aligned "
              "by the best rigid motion, ", f);
        if (ids[0]) { fputs("of ", f); rp_esc(f, ids); fputs(": ", f); }
        if (nfit > shown)
            fprintf(f, "discovery draws the first %d of the %d fitted trials in the manifest's order, not a selection by "
                       "fit; every trial's error is in the plots below and in the Trials table.</p>\n", shown, nfit);
        else fputs("every fitted trial.</p>\n", f);
    } else fputs("<p>Discovery wrote no track plots (run it with <code>--plot OUTDIR/discover</code>).</p>\n", f);
    // errors against each factor that varies (a factor with one value says nothing)
    if (pg->have_trials) {
        if (pg->d.nbias > 1) error_vs_factor(pg, RT_BIAS, "bias (deg)");
        if (pg->d.namp > 1) error_vs_factor(pg, RT_AMP, "amplitude (deg)");
        if (pg->d.nfreq > 1) error_vs_factor(pg, RT_FREQ, "frequency (Hz)");
    }
}

static void candidate_row(rp_page *pg, const tb_jv *c)
{
    FILE *f = pg->f;
    char pars[512], v[64];
    fputs("<tr><td class=\"t\">", f);
    rp_esc(f, tb_jv_str(J(c, "effect")));
    fputs("</td>", f);
    const tb_jv *fitted = J(c, "fitted");
    if (fitted && fitted->type == TB_JV_BOOL && !fitted->b) {
        fputs("<td class=\"t\" colspan=\"6\">not fitted: ", f);
        rp_esc(f, tb_jv_str(J(c, "reason")));
        fputs("</td></tr>\n", f);
        return;
    }
    params_text(pars, sizeof pars, J(c, "params"), J(c, "params_se"), NULL);
    fputs("<td class=\"t\">", f);
    rp_esc(f, pars);
    fputs("</td>", f);
    double h = tb_jv_num(J(c, "heldout_rms")), r = tb_jv_num(J(c, "reduction_pct")), p = tb_jv_num(J(c, "p_value"));
    rp_td_num(f, h, tb_fmt_length(v, sizeof v, h, NAN));
    rp_td_num(f, -r, tb_fmt_pct(v, sizeof v, -r));
    // a p value below the smallest double comes out as 0: say it is tiny, not nil
    rp_td_num(f, p, p == 0 ? "< 10\xe2\x81\xbb\xc2\xb3\xe2\x81\xb0\xe2\x81\xb0" : tb_fmt_value(v, sizeof v, p, 2, NULL));
    fprintf(f, "<td class=\"t\">%s%s</td>", tb_jv_true(J(c, "significant")) ? "significant" : "not significant",
            tb_jv_true(J(c, "improves_heldout")) ? ", improves held-out" : "");
    fputs("<td class=\"t msg\">", f);
    rp_esc(f, tb_jv_str(J(c, "reason")));
    fputs("</td></tr>\n", f);
}

// A plot against a factor with one value in the campaign says nothing.
static bool degenerate_plot(const rp_page *pg, const char *name)
{
    if (!pg->have_trials) return false;
    return (strstr(name, "freq") && pg->d.nfreq < 2) || (strstr(name, "bias") && pg->d.nbias < 2) ||
           (strstr(name, "amp") && pg->d.namp < 2);
}

// The trials to run next (discover --design N): the open questions with
// their power now and with the plan, and the planned trials.
static void plan_table(rp_page *pg, const tb_jv *pl);

// The plan of discover --design, else OUTDIR/discover/design.json (tailbeat
// design --json).
static void design_plan(rp_page *pg)
{
    const tb_jv *pl = J(&pg->disc, "design");
    if (pl && pl->type == TB_JV_OBJ) {
        plan_table(pg, pl);
        return;
    }
    char path[4400], err[200];
    snprintf(path, sizeof path, "%s/discover/design.json", pg->outdir);
    char *js = rp_slurp(path, NULL);
    tb_jv v;
    if (js && tb_jv_parse(js, &v, err, sizeof err) == 0) {
        plan_table(pg, &v);
        tb_jv_free(&v);
    }
    free(js);
}

static void plan_table(rp_page *pg, const tb_jv *pl)
{
    FILE *f = pg->f;
    const tb_jv *qs = J(pl, "questions"), *ts = J(pl, "trials");
    if (!pl || pl->type != TB_JV_OBJ) return;
    fputs("<p><b>The trials to run next</b>: ", f);
    rp_esc(f, tb_jv_str(J(pl, "message")) ? tb_jv_str(J(pl, "message")) : "");
    fputs("</p>\n", f);
    if (!qs || qs->type != TB_JV_ARR || qs->n == 0 || !ts || ts->type != TB_JV_ARR) return;
    fputs("<table><thead><tr><th class=\"t\">question</th><th>power now</th><th>with the plan</th></tr></thead><tbody>\n", f);
    for (int k = 0; k < qs->n; k++) {
        const tb_jv *q = &qs->items[k];
        fputs("<tr><td class=\"t\">", f);
        rp_esc(f, tb_jv_str(J(q, "kind")) ? tb_jv_str(J(q, "kind")) : "");
        fputs(" ", f);
        rp_esc(f, tb_jv_str(J(q, "name")) ? tb_jv_str(J(q, "name")) : "");
        fprintf(f, "</td><td>%.2f</td><td>%.2f</td></tr>\n", tb_jv_num(J(q, "power_now")), tb_jv_num(J(q, "power_planned")));
    }
    fputs("</tbody></table>\n<table class=\"sortable\"><thead><tr><th class=\"t\">trial</th><th>bias (deg)</th>"
          "<th>amplitude (deg)</th><th>frequency (Hz)</th><th>recorded from (s)</th><th>duration (s)</th>"
          "<th class=\"t\">reason</th><th>power</th></tr></thead><tbody>\n", f);
    for (int k = 0; k < ts->n; k++) {
        const tb_jv *t = &ts->items[k];
        fputs("<tr><td class=\"t\">", f);
        rp_esc(f, tb_jv_str(J(t, "trial")) ? tb_jv_str(J(t, "trial")) : "");
        fprintf(f, "</td><td>%.3g</td><td>%.3g</td><td>%.3g</td><td>%.3g</td><td>%.3g</td><td class=\"t\">",
                tb_jv_num(J(t, "bias_deg")), tb_jv_num(J(t, "amp_deg")), tb_jv_num(J(t, "freq_hz")),
                tb_jv_num(J(t, "record_from_s")), tb_jv_num(J(t, "duration_s")));
        rp_esc(f, tb_jv_str(J(t, "reason")) ? tb_jv_str(J(t, "reason")) : "");
        fprintf(f, "</td><td>%.2f</td></tr>\n", tb_jv_num(J(t, "power")));
    }
    fputs("</tbody></table>\n", f);
}

// --- the coefficients pattern by pattern ------------------------------------------------

// The value of a law's factor (formats.md: rad or Hz) at a plot's x (deg or Hz) of pattern quantity q
// (0 bias, 1 amplitude, 2 frequency); NaN when the law is not in that quantity.
static double law_g(const char *factor, int q, double x)
{
    const double rad = x * M_PI / 180;
    if (q == 0 && strcmp(factor, "abs(bias)") == 0) return fabs(rad);
    if (q == 0 && strcmp(factor, "bias^2") == 0) return rad * rad;
    if (q == 1 && strcmp(factor, "amp") == 0) return rad;
    if (q == 1 && strcmp(factor, "amp^2") == 0) return rad * rad;
    if (q == 2 && strcmp(factor, "freq") == 0) return x;
    return NAN;
}

// The extension's law on coefficient `coef` in pattern quantity q: its slope (NaN: none) and factor.
static double law_slope(const rp_page *pg, const char *coef, int q, const char **factor)
{
    const tb_jv *ext = J(&pg->disc, "extension");
    for (int k = 0; ext && ext->type == TB_JV_ARR && k < ext->n; k++) {
        const tb_jv *s = &ext->items[k];
        const char *kind = tb_jv_str(J(s, "kind")), *c = tb_jv_str(J(s, "coefficient")), *f = tb_jv_str(J(s, "factor"));
        if (!kind || strcmp(kind, "law") != 0 || !c || !f || strcmp(c, coef) != 0 || !isfinite(law_g(f, q, 1))) continue;
        *factor = f;
        return tb_jv_num(J(J(s, "params"), "c1"));
    }
    return NAN;
}

// One coefficient against one pattern quantity: the patterns' fits with their
// SEs, the held ones apart, the campaign's value, and the extension's law in
// that quantity when it has one.
static void coef_vs_factor(rp_page *pg, const tb_jv *pats, const char *coef, const char *label, int q, double c0)
{
    static const char *const QKEY[3] = {"bias_deg", "amp_deg", "freq_hz"};
    static const char *const QLABEL[3] = {"bias (deg)", "amplitude (deg)", "frequency (Hz)"};
    const int n = pats->n;
    double *buf = calloc((size_t)(7 * n + 2 * 41 + 2), sizeof *buf);
    if (!buf) return;
    double *x = buf, *y = x + n, *e = y + n, *hx = e + n, *hy = hx + n, *lx = hy + n, *ly = lx + 41, *cx = ly + 41, *cy = cx + 2;
    int m = 0, h = 0;
    double lo = INFINITY, hi = -INFINITY;
    for (int k = 0; k < n; k++) {
        const tb_jv *pt = &pats->items[k], *cv = J(pt, coef);
        double xv = tb_jv_num(J(pt, QKEY[q])), v = tb_jv_num(J(cv, "value"));
        if (!isfinite(xv) || !isfinite(v)) continue;
        lo = fmin(lo, xv);
        hi = fmax(hi, xv);
        if (tb_jv_true(J(cv, "held"))) { hx[h] = xv; hy[h++] = v; }
        else { x[m] = xv; y[m] = v; e[m++] = tb_jv_num(J(cv, "se")); }
    }
    tb_plot p = tb_plot_default();
    p.width = 380;
    p.height = 260;
    p.xlabel = QLABEL[q];
    p.ylabel = label;
    int i = tb_plot_add(&p, TB_PLOT_ERRBAR, x, y, (size_t)m, "pattern fit \xc2\xb1 SE", "#1f77b4");
    if (i >= 0) p.s[i].yerr = e;
    if (h) tb_plot_add(&p, TB_PLOT_POINTS, hx, hy, (size_t)h, "held (not identifiable there)", "#7f7f7f");
    cx[0] = lo; cx[1] = hi; cy[0] = cy[1] = c0;
    const char *factor = NULL;
    double c1 = law_slope(pg, coef, q, &factor);
    if (isfinite(c0) && !isfinite(c1)) {
        i = tb_plot_add(&p, TB_PLOT_LINE, cx, cy, 2, "campaign", "#2ca02c");
        if (i >= 0) p.s[i].dashed = 1;
    }
    if (isfinite(c0) && isfinite(c1) && hi > lo) { // the law c0 + c1 g across the range
        for (int k = 0; k < 41; k++) {
            lx[k] = lo + (hi - lo) * k / 40.0;
            ly[k] = c0 + c1 * law_g(factor, q, lx[k]);
        }
        tb_plot_add(&p, TB_PLOT_LINE, lx, ly, 41, "the law c0 + c1 g", "#d62728");
    }
    rp_inline_plot(pg, &p, NULL);
    free(buf);
}

// The paper's Table 2 for this campaign: every fitted base coefficient of
// every pattern, and the plots against each quantity that varies.
static void per_pattern_section(rp_page *pg)
{
    FILE *f = pg->f;
    const tb_jv *pp = J(&pg->disc, "per_pattern"), *pats = J(pp, "patterns"), *coefs = J(pp, "coefficients");
    if (!pp || !pats || pats->type != TB_JV_ARR || pats->n == 0 || !coefs || coefs->type != TB_JV_ARR) return;
    fputs("<p><b>Coefficients pattern by pattern</b> (each pattern's trials fitted alone, the model's effects held; "
          "a grey value is held at the campaign's: that pattern's trials do not determine it):</p>\n", f);
    fputs("<table class=\"sortable\"><thead><tr><th>bias (&deg;)</th><th>amp. (&deg;)</th><th>freq. (Hz)</th><th>trials</th>", f);
    for (int c = 0; c < coefs->n; c++) {
        const char *key = tb_jv_str(&coefs->items[c]), *label = key;
        for (size_t k = 0; key && k < sizeof BASE_NAMES / sizeof BASE_NAMES[0]; k++)
            if (strcmp(key, BASE_NAMES[k][0]) == 0) label = BASE_NAMES[k][1];
        fprintf(f, "<th>%s</th>", label ? label : "?"); // label is markup from the table
    }
    fputs("<th>RMS</th></tr></thead><tbody>\n", f);
    for (int k = 0; k < pats->n; k++) {
        const tb_jv *pt = &pats->items[k];
        if (tb_jv_true(J(pt, "failed"))) continue; // the note below says which failed
        char v[96];
        fputs("<tr>", f);
        rp_td_num(f, tb_jv_num(J(pt, "bias_deg")), rp_setting(v, sizeof v, tb_jv_num(J(pt, "bias_deg"))));
        rp_td_num(f, tb_jv_num(J(pt, "amp_deg")), rp_setting(v, sizeof v, tb_jv_num(J(pt, "amp_deg"))));
        rp_td_num(f, tb_jv_num(J(pt, "freq_hz")), rp_setting(v, sizeof v, tb_jv_num(J(pt, "freq_hz"))));
        snprintf(v, sizeof v, "%.0f", tb_jv_num(J(pt, "trials")));
        rp_td_num(f, tb_jv_num(J(pt, "trials")), v);
        for (int c = 0; c < coefs->n; c++) {
            const char *key = tb_jv_str(&coefs->items[c]);
            const tb_jv *cv = J(pt, key ? key : "");
            double x = tb_jv_num(J(cv, "value")), se = tb_jv_num(J(cv, "se"));
            bool held = tb_jv_true(J(cv, "held"));
            if (held) {
                tb_fmt_value(v, sizeof v, x, 3, NULL);
                fprintf(f, "<td data-v=\"%.10g\"><span class=\"note\">%s (held)</span></td>", x, v);
            } else {
                rp_td_num(f, x, tb_fmt_value_se(v, sizeof v, x, se, NULL));
            }
        }
        double rms = tb_jv_num(J(pt, "rms_m"));
        rp_td_num(f, rms, tb_fmt_length(v, sizeof v, rms, NAN));
        fputs("</tr>\n", f);
    }
    fputs("</tbody></table>\n", f);
    const char *note = tb_jv_str(J(pp, "note"));
    if (note && strstr(note, "failed")) { fputs("<p class=\"warn\">", f); rp_esc(f, note); fputs("</p>\n", f); }
    static const char *const QVARY[3] = {"bias", "amp", "freq"};
    const tb_jv *vary = J(pp, "varies"), *camp = J(pp, "campaign");
    for (int c = 0; c < coefs->n; c++) {
        const char *key = tb_jv_str(&coefs->items[c]);
        if (!key) continue;
        for (int q = 0; q < 3; q++)
            if (tb_jv_true(J(vary, QVARY[q]))) coef_vs_factor(pg, pats, key, key, q, tb_jv_num(J(camp, key)));
    }
}

void rp_section_discovery(rp_page *pg)
{
    FILE *f = pg->f;
    if (!pg->have_disc) {
        fputs("<p>Not shown: ", f);
        rp_esc(f, pg->disc_err);
        fputs(" (<code>tailbeat discover MANIFEST --json --plot OUTDIR/discover -o OUTDIR/discover/discover.json</code> "
              "adds it).</p>\n", f);
        return;
    }
    const tb_jv *inc = J(&pg->disc, "incomplete");
    if (inc && inc->type == TB_JV_OBJ) { // a stage after the answer failed
        fputs("<p class=\"warn\">Incomplete: the stage ", f);
        rp_esc(f, tb_jv_str(J(inc, "stage")) ? tb_jv_str(J(inc, "stage")) : "?");
        fputs(" failed (", f);
        rp_esc(f, tb_jv_str(J(inc, "error")) ? tb_jv_str(J(inc, "error")) : "?");
        fputs("); what it adds is missing below, the answer stands.</p>\n", f);
    }
    const char *sig = tb_jv_str(J(&pg->disc, "residual_signature"));
    if (sig) { fputs("<p>", f); rp_esc(f, sig); fputs("</p>\n", f); }
    const tb_jv *cands = J(&pg->disc, "candidates");
    if (cands && cands->type == TB_JV_ARR && cands->n) {
        fputs("<table class=\"sortable\"><thead><tr><th class=\"t\">candidate</th><th class=\"t\">parameters</th>"
              "<th>held-out error</th><th>change</th><th>p (F test)</th><th class=\"t\">verdict</th><th class=\"t\">note</th>"
              "</tr></thead><tbody>\n", f);
        for (int k = 0; k < cands->n; k++) candidate_row(pg, &cands->items[k]);
        fputs("</tbody></table>\n", f);
    }
    design_plan(pg);
    per_pattern_section(pg);
    char *names[128];
    int n = plot_files(pg, names, 128);
    for (int i = 0; i < n; i++) {
        if (strncmp(names[i], "track_", 6) != 0 && !degenerate_plot(pg, names[i])) {
            char path[4700];
            snprintf(path, sizeof path, "%s/discover/%s", pg->outdir, names[i]);
            rp_inline_svg_file(pg, path, "fig");
        }
        free(names[i]);
    }
    char path[4400];
    snprintf(path, sizeof path, "%s/discover/discover.json", pg->outdir);
    char *js = rp_slurp(path, NULL);
    if (js) {
        fputs("<details><summary>the whole discovery result (JSON, full precision)</summary><pre>", f);
        rp_esc(f, js);
        fputs("</pre></details>\n", f);
        free(js);
    }
}
