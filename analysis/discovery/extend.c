// Compositional extension of the model: the step loop, the backward check
// and the resampled stability of every step (see extend.h).
#include "extend_int.h"

#include <gsl/gsl_cdf.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "effects.h"
#include "laws.h"
#include "scores.h"
#include "screen.h"
#include "tailbeat/terms.h"

// --- the step loop -------------------------------------------------------------------------

// Listed effect e as the leading-step discovery fitted it: its last
// parameter held where that fit held it (a tail's lag with every phase
// fitted, a correction the campaign cannot separate).
static ext_cand leading_cand(const dz_ext_ctx *x, tb_effect_id e)
{
    ext_cand k = ext_effect_cand(e);
    k.hold_last = x->nfixed && x->nfixed[e] > 0;
    return k;
}

// The leading step and the base model, as the leading-step discovery fitted them.
static void seed_models(ext_run *r)
{
    const tb_discovery *out = r->out;
    const int nb = r->x->nb;
    for (int k = 0; k <= (out->effect ? 1 : 0); k++) {
        tb_effect_id e = k ? out->effect : TB_EFFECT_NONE;
        const tb_candidate *ca = &out->cand[e];
        ext_model *m = &r->m[k];
        memset(m, 0, sizeof *m);
        m->p = r->x->fitted[e];
        if (k) m->step[m->nsteps++] = leading_cand(r->x, e);
        const int npf = k ? ext_cand_np(&m->step[0]) : 0; // (a held last parameter is not the model's)
        m->fr.np = nb + npf;
        for (int i = 0; i < nb; i++) { m->fr.value[i] = ca->base[i]; m->fr.se[i] = ca->base_se[i]; }
        for (int i = 0; i < npf; i++) {
            m->fr.value[nb + i] = ca->params[i];
            m->fr.se[nb + i] = ca->params_se[i];
            m->fr.vif[nb + i] = ca->vif[i];
        }
        m->fr.rss = ca->rss_m2;
        m->fr.nobs = out->n_obs;
        m->fr.rho1 = ca->rho1;
        m->fr.n_eff = ca->n_eff;
        m->fr.iterations = ca->iterations;
        m->fr.converged = ca->converged;
        m->fr.decrement = ca->decrement;
        m->heldout_rms_m = ca->heldout_rms_m;
        m->refit_rms_m = ca->refit_rms_m;
        m->forecast_rms_m = ca->forecast_rms_m;
        m->p_value = k ? ca->p_value : NAN;
        m->nu_snap = ext_snap_take(r, &m->p);
    }
    r->nsteps = out->effect ? 1 : 0;
    // Contenders of the leading step, for the resamples: the winner and the
    // near misses.
    double thr = r->x->o->alpha / (r->x->nfit > 0 ? r->x->nfit : 1);
    r->alpha_step[0] = thr;
    if (out->effect) r->cont[0][r->ncont[0]++] = r->m[1];
    for (int e = 1; e < TB_EFFECT_COUNT && r->ncont[0] < EXT_MAX_CONT; e++) {
        const tb_candidate *ca = &out->cand[e];
        if (e == (int)out->effect || !ca->fitted || !ca->identifiable || !(ca->p_value < EXT_NEAR_MISS * thr) ||
            !(ca->reduction_pct >= 0.5 * r->x->o->min_gain_pct))
            continue;
        ext_model *m = &r->cont[0][r->ncont[0]++];
        *m = r->m[0];
        m->step[m->nsteps++] = leading_cand(r->x, (tb_effect_id)e);
        m->p = r->x->fitted[e];
        m->nu_snap = ext_snap_take(r, &m->p);
    }
}

// Listed effects that can still join the model: fitted at the leading step
// (allowed and identifiable), not yet in it, and within the fit's size.
static int pick_winner(const ext_run *r, const ext_model *fit, const bool *pass, int n, bool *near, double *a)
{
    double ne = INFINITY, best_rss = INFINITY;
    for (int i = 0; i < n; i++)
        if (fit[i].fr.rss < best_rss) { best_rss = fit[i].fr.rss; ne = fit[i].fr.n_eff; }
    int win = -1, win_effect = -1;
    for (int i = 0; i < n; i++) {
        if (!pass[i]) continue;
        a[i] = ext_aicc(&fit[i].fr, ne, ext_model_np(r, &fit[i]));
        if (win < 0 || a[i] < a[win] || (a[i] == a[win] && strcmp(ext_cand_name(&fit[i].step[fit[i].nsteps - 1]),
                                                                  ext_cand_name(&fit[win].step[fit[win].nsteps - 1])) < 0))
            win = i;
        if (fit[i].step[fit[i].nsteps - 1].kind == TB_STEP_EFFECT && (win_effect < 0 || a[i] < a[win_effect])) win_effect = i;
    }
    // Among the terms the data cannot tell from the best one (AICc within
    // daicc_indist), the simplest: the lowest degree, then the best AICc. A
    // constant side force hidden in real-shaped trials came out as sway:1
    // or sway:alpha*alpha (alpha^2 is a constant plus a ripple at twice the
    // beat), 0.001 mm of training RMS apart, by how far each fit had got in
    // its 22 iterations.
    const int best = win;
    if (win >= 0 && fit[win].step[fit[win].nsteps - 1].kind == TB_STEP_TERM) {
        int simple = win;
        for (int i = 0; i < n; i++) {
            const ext_cand *k = &fit[i].step[fit[i].nsteps - 1], *ks = &fit[simple].step[fit[simple].nsteps - 1];
            if (!pass[i] || k->kind != TB_STEP_TERM || !(a[i] - a[win] < r->x->o->daicc_indist)) continue;
            int d = tb_term_degree(&k->term), ds = tb_term_degree(&ks->term);
            if (d < ds || (d == ds && a[i] < a[simple])) simple = i;
        }
        win = simple;
    }
    // Likewise among the laws, the factor of lowest degree: over the three
    // amplitudes of a campaign, a drag law in amp and one in amp^2 fitted a
    // hidden linear law 0.001 mm of training RMS apart.
    if (win >= 0 && fit[win].step[fit[win].nsteps - 1].kind == TB_STEP_LAW) {
        int simple = win;
        for (int i = 0; i < n; i++) {
            const ext_cand *k = &fit[i].step[fit[i].nsteps - 1], *ks = &fit[simple].step[fit[simple].nsteps - 1];
            if (!pass[i] || k->kind != TB_STEP_LAW || !(a[i] - a[win] < r->x->o->daicc_indist)) continue;
            int d = dz_law_degree(k->law_factor), ds = dz_law_degree(ks->law_factor);
            if (d < ds || (d == ds && a[i] < a[simple])) simple = i;
        }
        win = simple;
    }
    // A listed effect wins when the data cannot tell it from the term (AICc
    // within daicc_indist, the band `indistinguishable` reports): it has a
    // physical name. (With a margin of 2, a hidden linear drag in real-shaped
    // trials lost to sway:v*alpha, 4.5 below it, a force in another equation
    // that the short windows cannot tell from it.)
    if (win >= 0 && win_effect >= 0 && a[win_effect] - a[best] < r->x->o->daicc_indist) win = win_effect;
    // The passing fits the data cannot tell from the winner.
    for (int i = 0; i < n && near; i++) near[i] = win >= 0 && i != win && pass[i] && fabs(a[i] - a[win]) < r->x->o->daicc_indist;
    return win;
}

// The fits a step's choice rests on, fitted on where they stopped short of
// converging (ext_settle_candidate): each passing fit (fit[i] of
// candidate s[i - first]; the first `first` are not refitted) whose AICc,
// less what its fit and the best one's may still lose (a fit's
// Gauss-Newton decrement is about the AICc it can still fall by), comes
// within the margin (daicc_indist) of the best passing fit's. Which
// candidates form the step's confidence set, and which is taken, then
// turns on converged fits, not on how far each got within its cap: on the
// 72 real trials a 1e-9 change of the data moved the fourth step's
// bias_offset, stopped at its cap, from 5.8 to beyond 6 of sway: v*abs(v).
static tb_status settle_step(ext_run *r, const ext_model *m, const screened *s, int first, ext_model *fit, bool *pass,
                             int n, double thr, const char *stage)
{
    bool done[1 + EXT_TOP + EXT_TOP_TERMS + EXT_TOP_LAWS] = {false};
    for (int round = 0; round < n; round++) {
        double ne = INFINITY, best_rss = INFINITY, a[1 + EXT_TOP + EXT_TOP_TERMS + EXT_TOP_LAWS];
        for (int i = 0; i < n; i++)
            if (fit[i].fr.rss < best_rss) { best_rss = fit[i].fr.rss; ne = fit[i].fr.n_eff; }
        int best = -1;
        for (int i = 0; i < n; i++) {
            a[i] = ext_aicc(&fit[i].fr, ne, ext_model_np(r, &fit[i]));
            if (pass[i] && (best < 0 || a[i] < a[best])) best = i;
        }
        if (best < 0) return TB_OK;
        const dz_fit_result *fb = &fit[best].fr;
        int next = -1;
        for (int i = first; i < n; i++)
            if (pass[i] && !done[i] && !fit[i].fr.converged && (next < 0 || a[i] < a[next]) &&
                dz_within_reach(a[i], false, fit[i].fr.decrement, a[best], fb->converged, fb->decrement, r->x->o->daicc_indist))
                next = i;
        if (next < 0) return TB_OK;
        done[next] = true;
        screened sc = s[next - first];
        sc.k = fit[next].step[fit[next].nsteps - 1]; // (with a hold its fit took: ext_try_candidate)
        tb_status st = ext_settle_candidate(r, m, &sc, thr, stage, &fit[next], &pass[next]);
        if (st) return st;
    }
    return TB_OK;
}

// A step's model confidence set (the winner and the passing fits near it,
// best AICc first, with their evidence) into conf (cap members); returns
// its size, 0 without a winner.
static int conf_set(const ext_model *fit, const bool *near, const double *a, int n, int win, tb_conf_member *conf, int cap)
{
    if (win < 0) return 0;
    int mem[TB_MAX_CONF], nm = 0;
    if (cap > TB_MAX_CONF) cap = TB_MAX_CONF;
    for (int i = 0; i < n && nm < cap; i++)
        if (i == win || near[i]) mem[nm++] = i;
    for (int i = 1; i < nm; i++) // by AICc, then name: the order does not follow the candidates'
        for (int j = i; j > 0; j--) {
            const int x = mem[j - 1], y = mem[j];
            const int c = strcmp(ext_cand_name(&fit[x].step[fit[x].nsteps - 1]), ext_cand_name(&fit[y].step[fit[y].nsteps - 1]));
            if (!(a[y] < a[x] || (a[y] == a[x] && c > 0))) break;
            mem[j - 1] = y;
            mem[j] = x;
        }
    double wsum = 0;
    for (int q = 0; q < nm; q++) wsum += exp(-0.5 * (a[mem[q]] - a[mem[0]]));
    for (int q = 0; q < nm; q++) {
        const int i = mem[q];
        const ext_cand *k = &fit[i].step[fit[i].nsteps - 1];
        tb_conf_member *c = &conf[q];
        snprintf(c->name, sizeof c->name, "%s", ext_cand_name(k));
        snprintf(c->kind, sizeof c->kind, "%s", k->kind == TB_STEP_EFFECT ? "effect" : k->kind == TB_STEP_TERM ? "term" : "law");
        c->daicc = a[i] - a[mem[0]];
        c->weight = exp(-0.5 * c->daicc) / wsum;
        c->heldout_rms_m = fit[i].heldout_rms_m;
        c->p_value = fit[i].p_value;
        c->taken = i == win;
    }
    return nm;
}

// Step k's winner, as the forward pass took it, and its confidence set.
static void note_step(ext_run *r, int k, const ext_model *fit, const bool *near, const double *a, int n, int win)
{
    r->fwd[k] = fit[win].step[fit[win].nsteps - 1];
    r->nconf[k] = conf_set(fit, near, a, n, win, r->conf[k], (int)(sizeof r->conf[k] / sizeof r->conf[k][0]));
    if (r->nfwd < k + 1) r->nfwd = k + 1;
}

// The leading step's model confidence set (out->conf) and its
// indistinguishable terms (out->indist_terms): the passing fits near the
// winner, with the winner when it is a term; a term near a listed winner
// marks the winner too (as select_effect marks effects).
static void note_indistinguishable(ext_run *r, const ext_model *fit, const bool *near, const double *a, int n, int win)
{
    tb_discovery *out = r->out;
    const int cap = (int)(sizeof out->indist_terms / sizeof out->indist_terms[0]);
    out->n_indist_terms = 0;
    out->n_conf = conf_set(fit, near, a, n, win, out->conf, (int)(sizeof out->conf / sizeof out->conf[0]));
    const int nm = out->n_conf;
    if (nm < 2) return;
    for (int i = 0; i < n; i++) {
        if (!near[i] && i != win) continue;
        const ext_cand *k = &fit[i].step[fit[i].nsteps - 1];
        if (k->kind == TB_STEP_EFFECT) out->indist[k->effect] = true;
        else if (out->n_indist_terms < cap)
            snprintf(out->indist_terms[out->n_indist_terms++], sizeof out->indist_terms[0], "%s", ext_cand_name(k));
    }
}

// Puts step k's winner first among its contenders for the resamples (the
// others move down; the last falls off when the table is full).
static void lead_contenders(ext_run *r, int k, const ext_model *win)
{
    int nc = r->ncont[k] < EXT_MAX_CONT ? r->ncont[k] : EXT_MAX_CONT - 1;
    for (int i = nc; i > 0; i--) r->cont[k][i] = r->cont[k][i - 1];
    r->cont[k][0] = *win;
    r->ncont[k] = nc + 1;
}

// After a step is taken, every trial's phase is scanned again under the new
// model (the base model's multi-start): a periodic nuisance has a valley per
// beat, and the one the model before the step chose need not be this one's.
// The step's model is refitted warm from the scanned phases and kept when
// that lowers its residual; its p value against the model before it and its
// held-out error are then its own again.
static tb_status rescan_phases(ext_run *r, int k)
{
    const dz_ext_ctx *x = r->x;
    ext_model *w = &r->m[k + 1];
    if (!w->p.nu || dz_count_nuis(x->c, x->train, x->ntrain, &w->p) == 0) return TB_OK;
    int *all = malloc((size_t)x->c->n * sizeof *all);
    if (!all) return tb_fail(TB_ERR_NOMEM, "discover: out of memory");
    for (int i = 0; i < x->c->n; i++) all[i] = i;
    ext_snap_use(r, w);
    ext_model e = *w;
    dz_progress_fit(x->pg, "phases", ext_cand_name(&w->step[k]));
    tb_status st = dz_scan_phases(x->c, all, x->c->n, &e.p, DZ_PHASE_STARTS, DZ_PHASE_REFINE);
    free(all);
    e.nu_snap = NULL; // from the scanned phases
    if (st == TB_OK) st = ext_fit_model(r, &e, x->train, x->ntrain, x->o->max_iter / 2 + 2);
    if (st) return st;
    if (x->o->verbose)
        fprintf(stderr, "discover: step %d: phases scanned again under %s: RMS %.3f -> %.3f mm\n", k + 1, ext_cand_name(&w->step[k]),
                1e3 * sqrt(w->fr.rss / (double)w->fr.nobs), 1e3 * sqrt(e.fr.rss / (double)e.fr.nobs));
    if (!(e.fr.rss < w->fr.rss)) {
        ext_snap_use(r, w);
        return TB_OK;
    }
    if ((st = ext_heldout_error(r, &e))) return st;
    e.p_value = dz_nested_p(r->m[k].fr.rss, e.fr.rss, (double)e.fr.nobs, e.fr.n_eff, ext_cand_np(&e.step[k]), ext_model_np(r, &e),
                            x->ntrain, NULL);
    *w = e;
    r->cont[k][0] = e;
    return TB_OK;
}

// One more step after r->nsteps: screen the listed effects (their own
// parameters fitted alone) and the term library (linearised), refit the best
// few of each jointly with everything before, test; the winner is added (*added).
static tb_status extend_once(ext_run *r, bool *added)
{
    const int k = r->nsteps;
    const ext_model *m = &r->m[k];
    *added = false;
    screened s[TB_EFFECT_COUNT + EXT_TOP_TERMS + EXT_TOP_LAWS];
    ext_cand ks[TB_EFFECT_COUNT];
    int n = ext_list_candidates(r, m, ks), nlib = 0, nlaw = 0;
    for (int i = 0; i < n; i++) s[i].k = ks[i];
    char stage[32];
    snprintf(stage, sizeof stage, "step %d", k + 1);
    int top = n < EXT_TOP ? n : EXT_TOP;
    dz_progress_expect(r->x->pg, n + top + EXT_TOP_TERMS + 5 + 2 * r->x->c->ngroups); // (5: the laws, the phase scan and refit too)
    tb_status st = ext_screen(r, m, s, n, stage);
    // The effects' best few, then the terms' best few, then the laws' that
    // may pass.
    int ntry = top;
    if (st == TB_OK) st = ext_screen_terms(r, m, s, &ntry, &nlib, stage);
    if (st == TB_OK) st = ext_screen_laws(r, m, s, &ntry, &nlaw, r->x->o->alpha / ((k == 0 ? r->x->nfit : n) + nlib), stage);
    if (st) return st;
    if (ntry == 0) {
        snprintf(r->why_stop, sizeof r->why_stop, "no candidate left to add after step %d", k);
        return TB_OK;
    }
    // Bonferroni over every candidate screened at this step (at the first,
    // the listed effects fitted by the leading-step discovery).
    double thr = r->x->o->alpha / ((k == 0 ? r->x->nfit : n) + nlib + nlaw);
    r->alpha_step[k] = thr;
    ext_model fit[EXT_TOP + EXT_TOP_TERMS + EXT_TOP_LAWS];
    bool pass[EXT_TOP + EXT_TOP_TERMS + EXT_TOP_LAWS] = {false};
    for (int i = 0; i < ntry; i++)
        if ((st = ext_try_candidate(r, m, &s[i], thr, stage, &fit[i], &pass[i]))) return st;
    if ((st = settle_step(r, m, s, 0, fit, pass, ntry, thr, stage))) return st;
    bool near[EXT_TOP + EXT_TOP_TERMS + EXT_TOP_LAWS];
    double aicc[EXT_TOP + EXT_TOP_TERMS + EXT_TOP_LAWS];
    int win = pick_winner(r, fit, pass, ntry, near, aicc);
    if (win >= 0 && k == 0) note_indistinguishable(r, fit, near, aicc, ntry, win);
    if (win >= 0) note_step(r, k, fit, near, aicc, ntry, win);
    if (win < 0) {
        snprintf(r->why_stop, sizeof r->why_stop, "no further candidate passes the tests after step %d (best: %s, p %.2g)",
                 k, ext_cand_name(&s[0].k), fit[0].p_value);
        return TB_OK;
    }
    r->m[k + 1] = fit[win];
    r->nsteps++;
    *added = true;
    // The winner is contender 0 (before any near misses of the leading step's table).
    lead_contenders(r, k, &fit[win]);
    for (int i = 0; i < ntry && r->ncont[k] < EXT_MAX_CONT; i++)
        if (i != win && fit[i].p_value < EXT_NEAR_MISS * thr &&
            100 * (1 - fit[i].heldout_rms_m / m->heldout_rms_m) >= 0.5 * r->x->o->min_gain_pct)
            r->cont[k][r->ncont[k]++] = fit[i];
    return rescan_phases(r, k);
}

// The leading listed effect against the term library: at every step the
// terms compete with the listed effects, the first included. The terms are
// screened about the base model and the best few refitted with it; one leads
// only when its AICc beats the effect's by more than the near tie (the
// effect has a physical name). Unopposed, a listed effect that passes its
// own tests could lead where a term that gains far more on held-out trials
// is the cause (a hidden surge force in alphadot^2 mimicked by aoa_drag).
static tb_status contest_leading(ext_run *r)
{
    if (r->nsteps == 0) return TB_OK; // (no effect leads: the forward pass screens the terms)
    const size_t n = (size_t)r->x->c->n;
    const ext_model *m0 = &r->m[0];
    screened s[EXT_TOP_TERMS + EXT_TOP_LAWS];
    int ntry = 0, nlib = 0, nlaw = 0;
    tb_status st;
    dz_nuis *keep = ext_nu_save(&m0->p, n, &st); // the terms' fits share the base model's nuisances
    dz_progress_expect(r->x->pg, 4 + EXT_TOP_TERMS + 2 * r->x->c->ngroups); // (with the phase scan and refit after it)
    if (st == TB_OK) st = ext_screen_terms(r, m0, s, &ntry, &nlib, "step 1");
    if (st == TB_OK) st = ext_screen_laws(r, m0, s, &ntry, &nlaw, r->x->o->alpha / (r->x->nfit + nlib), "step 1");
    ext_model fit[1 + EXT_TOP_TERMS + EXT_TOP_LAWS];
    bool pass[1 + EXT_TOP_TERMS + EXT_TOP_LAWS] = {false};
    fit[0] = r->m[1];
    pass[0] = true;
    // Bonferroni over the listed effects fitted, the terms and the laws screened.
    double thr = r->x->o->alpha / (r->x->nfit + nlib + nlaw);
    for (int i = 0; i < ntry && st == TB_OK; i++) st = ext_try_candidate(r, m0, &s[i], thr, "step 1", &fit[1 + i], &pass[1 + i]);
    if (st == TB_OK) st = settle_step(r, m0, s, 1, fit, pass, 1 + ntry, thr, "step 1");
    bool near[1 + EXT_TOP_TERMS + EXT_TOP_LAWS];
    double aicc[1 + EXT_TOP_TERMS + EXT_TOP_LAWS];
    int win = st == TB_OK ? pick_winner(r, fit, pass, 1 + ntry, near, aicc) : 0;
    if (st == TB_OK && win > 0) memset(r->out->indist, 0, sizeof r->out->indist); // the listed ones were near the effect
    if (st == TB_OK) note_indistinguishable(r, fit, near, aicc, 1 + ntry, win);
    if (st == TB_OK && win >= 0) note_step(r, 0, fit, near, aicc, 1 + ntry, win);
    if (win <= 0) {
        ext_nu_restore(&m0->p, keep, n);
        free(keep);
        return st;
    }
    free(keep);
    if (r->x->o->verbose)
        fprintf(stderr, "discover: step 1: %s leads before the listed %s\n", ext_cand_name(&s[win - 1].k), ext_cand_name(&r->m[1].step[0]));
    r->m[1] = fit[win];
    r->alpha_step[0] = thr;
    // Contenders: the term, then the listed effect and its near misses.
    lead_contenders(r, 0, &fit[win]);
    return TB_OK;
}

static tb_status forward_steps(ext_run *r)
{
    int max_steps = r->x->o->max_steps > 0 ? r->x->o->max_steps : TB_DEFAULT_STEPS;
    if (max_steps > TB_MAX_STEPS) max_steps = TB_MAX_STEPS;
    // Without a leading effect the term library still gets its turn.
    bool added = true;
    while (added && r->nsteps < max_steps) {
        tb_status st = extend_once(r, &added);
        if (st) return st;
    }
    if (added && r->nsteps >= max_steps)
        snprintf(r->why_stop, sizeof r->why_stop, "stopped at the limit of %d steps", max_steps);
    return TB_OK;
}

// --- the backward check ------------------------------------------------------------------

// The final model without step j, refitted (warm).
static tb_status without_step(ext_run *r, const ext_model *m, int j, ext_model *red)
{
    *red = *m;
    ext_cand_off(&m->step[j], &red->p);
    for (int i = j; i + 1 < m->nsteps; i++) red->step[i] = m->step[i + 1];
    red->nsteps--;
    dz_progress_fit(r->x->pg, "backward check", ext_cand_name(&m->step[j]));
    tb_status st = ext_fit_model(r, red, r->x->train, r->x->ntrain, r->x->o->max_iter / 2 + 2);
    return st ? st : ext_heldout_error(r, red);
}

// After a drop, the kept steps are put in order again and the models of the
// first k steps refitted (the forward pass's intermediate models are no
// longer nested in the final one). Step k is the kept step that, added alone
// to the model of the steps before it (from its start values), passes the
// forward pass's tests there (the nested test at that step's level and the
// held-out gain) with the best AICc; the best AICc when none passes: the
// forward order can name first a step that helps only beside a later one,
// and alone worsens the held-out error. The chosen
// step's model is also refitted from the final model's values (the later
// steps off), and the better of the two fits kept: from that start alone,
// 22 iterations could end above the smaller model (p = 1). The final model
// is refitted in the new order.
static tb_status refit_prefixes(ext_run *r)
{
    ext_model *fin = &r->m[r->nsteps];
    const size_t n = (size_t)r->x->c->n;
    const int iters = r->x->o->max_iter / 2 + 2;
    bool moved = false;
    tb_status st = TB_OK;
    for (int k = 1; k < r->nsteps && st == TB_OK; k++) {
        ext_snap_use(r, fin);
        dz_nuis *start = ext_nu_save(&fin->p, n, &st), *fit_nu[TB_MAX_STEPS] = {NULL};
        ext_model fit[TB_MAX_STEPS], best;
        bool pass[TB_MAX_STEPS] = {false};
        int nf = 0, bj = -1, npass = 0;
        double ne = INFINITY, low = INFINITY;
        for (int j = k - 1; j < fin->nsteps && st == TB_OK; j++, nf++) {
            ext_model *b = &fit[nf];
            *b = r->m[k - 1];
            b->step[k - 1] = fin->step[j];
            b->nsteps = k;
            ext_cand_start(&b->step[k - 1], &b->p);
            ext_nu_restore(&b->p, start, n);
            b->nu_snap = NULL; // from the final model's nuisances
            dz_progress_fit(r->x->pg, "refit", ext_cand_name(&fin->step[j]));
            st = ext_fit_model(r, b, r->x->train, r->x->ntrain, iters);
            if (st == TB_OK) fit_nu[nf] = ext_nu_save(&b->p, n, &st);
            if (st == TB_OK) st = ext_heldout_error(r, b);
            if (st == TB_OK) {
                double p = dz_nested_p(r->m[k - 1].fr.rss, b->fr.rss, (double)b->fr.nobs, b->fr.n_eff, ext_cand_np(&b->step[k - 1]),
                                       ext_model_np(r, b), r->x->ntrain, NULL);
                pass[nf] = p < r->alpha_step[k - 1] &&
                           100 * (1 - b->heldout_rms_m / r->m[k - 1].heldout_rms_m) >= r->x->o->min_gain_pct;
                npass += pass[nf];
            }
            if (st == TB_OK && b->fr.rss < low) { low = b->fr.rss; ne = b->fr.n_eff; }
        }
        // The best AICc among the steps that pass the forward pass's tests
        // here (all of them when none does).
        for (int i = 0; i < nf && st == TB_OK; i++) {
            if (npass && !pass[i]) continue;
            if (bj < 0 || ext_aicc(&fit[i].fr, ne, ext_model_np(r, &fit[i])) < ext_aicc(&fit[bj - (k - 1)].fr, ne, ext_model_np(r, &fit[bj - (k - 1)])))
                bj = k - 1 + i;
        }
        const dz_nuis *best_nu = bj >= 0 ? fit_nu[bj - (k - 1)] : NULL;
        if (st == TB_OK) best = fit[bj - (k - 1)];
        if (st == TB_OK && bj != k - 1) { // the chosen step moves to position k - 1
            ext_cand t = fin->step[k - 1];
            fin->step[k - 1] = fin->step[bj];
            fin->step[bj] = t;
            moved = true;
        }
        ext_model a = *fin;
        for (int j = k; j < fin->nsteps; j++) ext_cand_off(&fin->step[j], &a.p);
        a.nsteps = k;
        ext_nu_restore(&a.p, start, n);
        a.nu_snap = NULL;
        if (st == TB_OK) st = ext_fit_model(r, &a, r->x->train, r->x->ntrain, iters);
        if (st == TB_OK && a.fr.rss < best.fr.rss) r->m[k] = a;
        else if (st == TB_OK) {
            ext_nu_restore(&best.p, best_nu, n);
            r->m[k] = best;
            r->m[k].nu_snap = ext_snap_take(r, &best.p);
        }
        free(start);
        for (int i = 0; i < nf; i++) free(fit_nu[i]);
        if (st == TB_OK) st = ext_heldout_error(r, &r->m[k]);
        if (st) break;
        ext_model *m = &r->m[k];
        m->p_value = dz_nested_p(r->m[k - 1].fr.rss, m->fr.rss, (double)m->fr.nobs, m->fr.n_eff, ext_cand_np(&m->step[k - 1]),
                                 ext_model_np(r, m), r->x->ntrain, NULL);
    }
    if (st == TB_OK && moved) { // its parameters in the new order
        dz_progress_fit(r->x->pg, "refit", "the final model");
        st = ext_fit_model(r, fin, r->x->train, r->x->ntrain, iters);
        if (st == TB_OK) st = ext_heldout_error(r, fin);
    }
    if (st) return st;
    fin->p_value = dz_nested_p(r->m[r->nsteps - 1].fr.rss, fin->fr.rss, (double)fin->fr.nobs, fin->fr.n_eff,
                               ext_cand_np(&fin->step[fin->nsteps - 1]), ext_model_np(r, fin), r->x->ntrain, NULL);
    return TB_OK;
}

// Every step but the last (which was tested with all others in) must still
// pass the nested test (Bonferroni over the steps) and improve the held-out
// error once the later steps are in; the weakest failing one is dropped and
// the check repeated.
static tb_status backward_check(ext_run *r)
{
    const dz_ext_ctx *x = r->x;
    bool dropped = false;
    while (r->nsteps >= 1) {
        ext_model *fin = &r->m[r->nsteps];
        // A step whose parameters the later steps moved out of their
        // physical range (a drag law falling to zero at one amplitude) is
        // not that effect any more: dropped first.
        char why[200];
        int bad = -1;
        for (int j = 0; j < fin->nsteps && bad < 0; j++)
            if (!ext_step_physical(r, &fin->step[j], &fin->p, why, sizeof why)) bad = j;
        if (bad >= 0) {
            size_t len = strlen(r->out->extension_note);
            snprintf(r->out->extension_note + len, sizeof r->out->extension_note - len,
                     "%s dropped: in the final model %s. ", ext_cand_name(&fin->step[bad]), why);
            ext_model red;
            if (r->nsteps >= 2) {
                tb_status st = without_step(r, fin, bad, &red);
                if (st) return st;
            }
            r->nsteps--;
            if (r->nsteps >= 1) r->m[r->nsteps] = red; // (none left: the base model m[0] stands)
            dropped = true;
            continue;
        }
        if (r->nsteps < 2) break;
        dz_progress_expect(x->pg, r->nsteps - 1 + 2 * x->c->ngroups);
        int worst = -1;
        double worst_p = -1, worst_gain = NAN;
        ext_model red, worst_red;
        for (int j = 0; j + 1 < fin->nsteps; j++) {
            tb_status st = without_step(r, fin, j, &red);
            if (st) return st;
            int q = ext_cand_np(&fin->step[j]);
            double p = dz_nested_p(red.fr.rss, fin->fr.rss, (double)fin->fr.nobs, fin->fr.n_eff, q, ext_model_np(r, fin),
                                   x->ntrain, NULL);
            double gain = 100 * (1 - fin->heldout_rms_m / red.heldout_rms_m);
            bool keep = p < x->o->alpha / fin->nsteps && gain >= x->o->min_gain_pct;
            if (!keep && p > worst_p) { worst = j; worst_p = p; worst_gain = gain; worst_red = red; }
        }
        if (worst < 0) break;
        size_t len = strlen(r->out->extension_note);
        snprintf(r->out->extension_note + len, sizeof r->out->extension_note - len,
                 "%s dropped by the backward check (p %.2g, held-out gain %.2g %% once the later steps are in). ",
                 ext_cand_name(&fin->step[worst]), worst_p, worst_gain);
        r->nsteps--;
        r->m[r->nsteps] = worst_red;
        dropped = true;
    }
    if (!dropped) return TB_OK;
    // The resamples then test each remaining step on its own path.
    for (int k = 0; k < r->nsteps; k++) r->ncont[k] = 0;
    tb_status st = refit_prefixes(r);
    for (int k = 0; k < r->nsteps; k++) r->cont[k][r->ncont[k]++] = r->m[k + 1];
    return st;
}

// --- a listed effect's preference, in the final model -----------------------------------

// The final model with its step j (a term or a law) replaced by the listed
// effect of contender cm, fitted warm (the effect at its values there).
static tb_status with_listed(ext_run *r, const ext_model *fin, int j, const ext_model *cm, ext_model *sw)
{
    const ext_cand *kc = &cm->step[cm->nsteps - 1];
    *sw = *fin;
    ext_cand_off(&fin->step[j], &sw->p);
    sw->step[j] = *kc;
    for (int i = 0; i < tb_effect_nparams(kc->effect); i++) {
        const size_t off = dz_effect_pdesc(kc->effect, i)->off;
        *(double *)((char *)&sw->p + off) = *(const double *)((const char *)&cm->p + off);
    }
    dz_progress_fit(r->x->pg, "listed check", ext_cand_name(kc));
    tb_status st = ext_fit_model(r, sw, r->x->train, r->x->ntrain, r->x->o->max_iter / 2 + 2);
    return st ? st : ext_heldout_error(r, sw);
}

// A term or a law that took its step from a listed effect among that
// step's contenders gives way to it where, in the final model, the listed
// effect fits as well (AICc within daicc_indist, the near tie at which
// pick_winner prefers a listed effect), determined and physical, and the
// held-out error is no worse by min_gain: the preference judged on the
// whole model, not on the order the steps came in. (A bias offset and a
// tail gain hidden together came out as yaw:u*abs(u), which led the
// bias offset by 12 in AICc before the tail gain was in, then the tail gain.)
// The models of the first k steps are refitted on the new path and the
// backward check run again. *swapped: whether any step gave way.
static tb_status listed_swaps(ext_run *r, bool *swapped)
{
    const dz_ext_ctx *x = r->x;
    *swapped = false;
    ext_model *fin = &r->m[r->nsteps];
    for (int j = 0; j < fin->nsteps; j++) {
        if (fin->step[j].kind == TB_STEP_EFFECT) continue;
        ext_model best;
        double a_best = INFINITY, a_fin = NAN;
        for (int c = 0; c < r->ncont[j]; c++) {
            const ext_model *cm = &r->cont[j][c];
            const ext_cand *kc = &cm->step[cm->nsteps - 1];
            if (kc->kind != TB_STEP_EFFECT || ext_in_model(fin, kc)) continue;
            // One far behind at its own step is not refitted: on the real
            // trials the listed rivals of the terms and the law were 130 to
            // 520 behind in the final model too (c == 0: the step's winner).
            const ext_model *w = &r->cont[j][0];
            const double ne0 = cm->fr.rss < w->fr.rss ? cm->fr.n_eff : w->fr.n_eff;
            if (c > 0 && ext_aicc(&cm->fr, ne0, ext_model_np(r, cm)) - ext_aicc(&w->fr, ne0, ext_model_np(r, w)) >
                             EXT_SWAP_BEHIND * x->o->daicc_indist)
                continue;
            ext_model sw;
            tb_status st = with_listed(r, fin, j, cm, &sw);
            ext_snap_use(r, fin); // the shared nuisances back to the final model's (its fit moved them)
            if (st) return st;
            // Its parameters determined (by the steps' rule) and every step physical.
            const int q = ext_cand_np(kc);
            bool ok = true;
            int off = x->nb; // the effect's first parameter in the fit (the steps before it, in order)
            for (int i = 0; i < j; i++) off += ext_cand_np(&sw.step[i]);
            for (int i = 0; i < q && ok; i++)
                ok = !dz_param_confounded(sw.fr.value[off + i], sw.fr.se[off + i], sw.fr.vif[off + i],
                                          dz_effect_off_value(kc->effect, i), x->o->vif_max);
            char why[200];
            for (int i = 0; i < sw.nsteps && ok; i++) ok = ext_step_physical(r, &sw.step[i], &sw.p, why, sizeof why);
            ok = ok && sw.heldout_rms_m <= fin->heldout_rms_m * (1 + 0.01 * x->o->min_gain_pct);
            const double ne = sw.fr.rss < fin->fr.rss ? sw.fr.n_eff : fin->fr.n_eff;
            const double a_sw = ext_aicc(&sw.fr, ne, ext_model_np(r, &sw));
            a_fin = ext_aicc(&fin->fr, ne, ext_model_np(r, fin));
            if (x->o->verbose)
                fprintf(stderr, "discover: listed check: %s in place of %s: RMS %.3f mm (the final model's %.3f), AICc %+.3g%s\n",
                        ext_cand_name(kc), ext_cand_name(&fin->step[j]), 1e3 * sqrt(sw.fr.rss / (double)sw.fr.nobs),
                        1e3 * sqrt(fin->fr.rss / (double)fin->fr.nobs), a_sw - a_fin, ok ? "" : " (not determined, not physical or worse held out)");
            if (ok && a_sw - a_fin < x->o->daicc_indist && a_sw < a_best) {
                a_best = a_sw;
                best = sw;
            }
        }
        if (!isfinite(a_best)) continue;
        size_t len = strlen(r->out->extension_note);
        snprintf(r->out->extension_note + len, sizeof r->out->extension_note - len,
                 "%s gave way to the listed %s, which fits the final model as well (AICc %+.2g). ",
                 ext_cand_name(&fin->step[j]), ext_cand_name(&best.step[j]), a_best - a_fin);
        *fin = best;
        ext_snap_use(r, fin);
        *swapped = true;
    }
    return TB_OK;
}

static tb_status listed_check(ext_run *r)
{
    bool swapped = false;
    tb_status st = r->nsteps > 0 ? listed_swaps(r, &swapped) : TB_OK;
    if (st || r->nsteps == 0 || !swapped) return st;
    // The new path: its models refitted, its contenders its own steps (as
    // after a drop), and the backward check again.
    for (int k = 0; k < r->nsteps; k++) r->ncont[k] = 0;
    st = refit_prefixes(r);
    for (int k = 0; k < r->nsteps; k++) r->cont[k][r->ncont[k]++] = r->m[k + 1];
    return st ? st : backward_check(r);
}

// --- the result ----------------------------------------------------------------------------


// A law step's names and its sentence, over the range its factor spans in the trials.
static void write_law(const ext_run *r, const ext_cand *kc, const dz_params *p, tb_ext_step *s)
{
    const dz_campaign *c = r->x->c;
    snprintf(s->coefficient, sizeof s->coefficient, "%s", dz_law_coef_name(kc->law_coef));
    snprintf(s->factor, sizeof s->factor, "%s", dz_law_factor_name(kc->law_factor));
    double lo = INFINITY, hi = -INFINITY;
    for (int i = 0; i < c->n; i++) {
        double g = dz_law_g(kc->law_factor, &c->tr[i].pat);
        lo = fmin(lo, g);
        hi = fmax(hi, g);
    }
    double c0[TB_BASE_NPARAMS];
    dz_base_values(p, c0);
    dz_law_meaning(kc->law_coef, kc->law_factor, c0[kc->law_coef], p->law[kc->law_coef][kc->law_factor], lo, hi, s->meaning,
                   sizeof s->meaning);
}

static tb_status write_steps(ext_run *r)
{
    tb_discovery *out = r->out;
    const ext_model *fin = &r->m[r->nsteps];
    int off = r->x->nb;
    bool fwd_same = true;
    // The final model's own nuisances for its terms' meanings (the backward
    // check's and the listed check's fits moved the shared arrays).
    ext_snap_use(r, fin);
    out->n_steps = r->nsteps;
    // The SEs with the identified body uncertain, where the fits hold it.
    const bool held = ext_body_held(r);
    double se_fin[DZ_MAXP], se_at[DZ_MAXP];
    tb_status st = ext_se_with_body(r, fin, se_fin);
    if (st) return st;
    for (int k = 0; k < r->nsteps; k++) {
        tb_ext_step *s = &out->steps[k];
        memset(s, 0, sizeof *s);
        const ext_cand *kc = &fin->step[k];
        s->kind = kc->kind;
        s->effect = kc->kind == TB_STEP_EFFECT ? kc->effect : TB_EFFECT_NONE;
        s->np = ext_cand_np(kc);
        if (k + 1 == r->nsteps) memcpy(se_at, se_fin, sizeof se_at); // (the final model)
        else if ((st = ext_se_with_body(r, &r->m[k + 1], se_at))) return st;
        s->se_with_body = held;
        for (int i = 0; i < s->np; i++) {
            s->params[i] = fin->fr.value[off + i];
            s->params_se[i] = se_fin[off + i];
            s->params_at_step[i] = r->m[k + 1].fr.value[off + i]; // (the model up to step k shares the layout)
            s->params_at_step_se[i] = se_at[off + i];
            s->params_se_given_body[i] = fin->fr.se[off + i];
            s->params_at_step_se_given_body[i] = r->m[k + 1].fr.se[off + i];
        }
        off += s->np;
        if (kc->kind == TB_STEP_EFFECT && kc->hold_last) { // the held parameter, at its value, no SE (as a candidate's)
            const int h = s->np++;
            s->params[h] = s->params_at_step[h] = dz_effect_off_value(kc->effect, h);
            s->params_se[h] = s->params_at_step_se[h] = s->params_se_given_body[h] = s->params_at_step_se_given_body[h] = NAN;
        }
        // The forward pass's set, while every step up to this one is the
        // forward pass's (the backward check drops and refits).
        fwd_same &= k < r->nfwd && ext_same_cand(kc, &r->fwd[k]);
        if (fwd_same) {
            s->n_conf = r->nconf[k];
            memcpy(s->conf, r->conf[k], (size_t)s->n_conf * sizeof s->conf[0]);
        }
        s->p_value = r->m[k + 1].p_value;
        s->heldout_rms_m = r->m[k + 1].heldout_rms_m;
        s->refit_rms_m = r->m[k + 1].refit_rms_m;
        s->forecast_rms_m = r->m[k + 1].forecast_rms_m;
        s->reduction_pct = 100 * (1 - s->heldout_rms_m / r->m[0].heldout_rms_m);
        s->stability = NAN;
        s->iterations = r->m[k + 1].fr.iterations;
        s->converged = r->m[k + 1].fr.converged;
        s->decrement = r->m[k + 1].fr.decrement;
        if (kc->kind == TB_STEP_TERM) {
            snprintf(s->equation, sizeof s->equation, "%s", tb_equation_name(kc->term.eq));
            tb_term_format_expr(&kc->term, s->term, sizeof s->term);
            st = dz_term_meaning(r->x->c, r->x->train, r->x->ntrain, &fin->p, &kc->term, s->params[0], s->meaning,
                                 sizeof s->meaning);
            if (st) return st;
        }
        if (kc->kind == TB_STEP_LAW) write_law(r, kc, &fin->p, s);
    }
    // What the data cannot tell from the leading step was found against the
    // forward pass's first step: it no longer applies when the backward
    // check dropped or moved that step.
    if (r->nsteps == 0 || r->nfwd == 0 || !ext_same_cand(&fin->step[0], &r->fwd[0])) {
        memset(out->indist, 0, sizeof out->indist);
        out->n_indist_terms = 0;
        out->n_conf = 0;
    }
    // A leading step dropped by the backward check leaves the next one
    // leading; `effect` names listed effects only (none when a term leads).
    if (r->nsteps > 0) out->effect = out->steps[0].kind == TB_STEP_EFFECT ? out->steps[0].effect : TB_EFFECT_NONE;
    size_t len = strlen(out->extension_note);
    if (r->why_stop[0]) snprintf(out->extension_note + len, sizeof out->extension_note - len, "%s.", r->why_stop);
    return TB_OK;
}

// The models of the extension share the leading candidate's nuisances (and,
// before a leading step, the base model's), which every later candidate fit
// and every stability fold moves. The base model's (with their SEs) are put
// back as they were (`keep`), and the final model's are refitted from them
// with the model held fixed, on the training trials and then the held-out
// ones, so that the residuals and nuisances reported for both are their own.
static tb_status settle_nuisances(ext_run *r, const dz_nuis *keep, const dz_nuis *pre, dz_params *final)
{
    const dz_ext_ctx *x = r->x;
    if (!keep) return TB_OK;
    const size_t n = (size_t)x->c->n;
    ext_nu_restore(&x->fitted[0], keep, n);
    if (r->nsteps == 0 || !final->nu || dz_count_nuis(x->c, x->train, x->ntrain, final) == 0) return TB_OK;
    // Its own nuisances (without a leading listed effect the extension would
    // share the base model's, and refitting them in place would overwrite
    // the base model's), refitted from two starts, the better kept: the base
    // model's (a close start, where the ones the folds moved can sit in
    // another valley of a periodic phase), and those of the extension before
    // the folds (from the base model's alone, the extended model can end
    // above the base model).
    if (x->final_nu && x->final_nu_se) {
        final->nu = x->final_nu;
        final->nu_se = x->final_nu_se;
        if (x->fitted[0].nu_se) memcpy(final->nu_se, x->fitted[0].nu_se, n * sizeof *keep);
    }
    if (final->nu == x->fitted[0].nu) pre = NULL; // (no array of its own: the base model's start only)
    dz_fit_result fa, fb;
    memcpy(final->nu, keep, n * sizeof *keep);
    tb_status st = dz_fit(x->c, x->train, x->ntrain, final, 0, NULL, x->o->max_iter, &fa);
    dz_nuis *a = st == TB_OK && pre ? ext_nu_save(final, n, &st) : NULL;
    if (st == TB_OK && pre) {
        memcpy(final->nu, pre, n * sizeof *pre);
        st = dz_fit(x->c, x->train, x->ntrain, final, 0, NULL, x->o->max_iter, &fb);
        if (st == TB_OK && fa.rss < fb.rss) ext_nu_restore(final, a, n);
    }
    free(a);
    double ss;
    size_t ns;
    if (st == TB_OK && x->ntest) st = dz_heldout_ss(x->c, x->test, x->ntest, final, DZ_HELDOUT_ITER, &ss, &ns);
    return st;
}

// --- a step on the side -----------------------------------------------------------------

// The step tb_discover_opts.probe names, fitted alone on the base model as a
// candidate of the leading step would be (a listed effect: as the
// leading-step discovery fitted it), at the leading step's threshold. It
// competes with nothing: the nuisances its fit moves are put back. A declared
// subset probes the whole set's leading step, to say by how much the subset
// would name it (it can pass there too, with a smaller held-out gain than
// the subset's own leading step).
static tb_status fit_probe(ext_run *r)
{
    const dz_ext_ctx *x = r->x;
    tb_probe *pr = &r->out->probe;
    memset(pr, 0, sizeof *pr);
    pr->p_value = pr->reduction_pct = NAN;
    if (!x->o->probe[0]) return TB_OK;
    snprintf(pr->name, sizeof pr->name, "%s", x->o->probe);
    tb_effect_id e;
    if (tb_effect_parse(x->o->probe, &e) == TB_OK) {
        const tb_candidate *ca = &r->out->cand[e];
        pr->fitted = ca->fitted;
        snprintf(pr->reason, sizeof pr->reason, "%s", ca->fitted ? "" : ca->reason[0] ? ca->reason : "not among the effects tried");
        pr->p_value = ca->p_value;
        pr->reduction_pct = ca->reduction_pct;
        pr->passes = ca->fitted && ca->identifiable && ca->significant && ca->improves;
        return TB_OK;
    }
    tb_term t;
    if (tb_term_parse(x->o->probe, &t)) return TB_ERR_INPUT;
    const ext_model *m0 = &r->m[0];
    if (ext_model_np(r, m0) + 1 > DZ_MAXP) {
        snprintf(pr->reason, sizeof pr->reason, "no room for another parameter in the fit");
        return TB_OK;
    }
    tb_status st;
    dz_nuis *keep = ext_nu_save(&m0->p, (size_t)x->c->n, &st);
    if (st) return st;
    ext_snap_use(r, m0);
    dz_progress_fit(x->pg, "probe", x->o->probe);
    dz_term_rank rk;
    st = dz_screen_terms(x->c, x->train, x->ntrain, &m0->p, &t, 1, &rk);
    if (st == TB_OK && !isfinite(rk.coef_lin)) snprintf(pr->reason, sizeof pr->reason, "its linearised fit failed");
    if (st == TB_OK && isfinite(rk.coef_lin)) {
        screened sc = {.k = ext_term_cand(&rk), .p = m0->p, .nu_snap = m0->nu_snap};
        ext_cand_start(&sc.k, &sc.p);
        tb_term lib[TB_DISCOVER_MAX_TERMS];
        const int nlib = ext_term_library(x, lib); // (its size: the leading step's Bonferroni count)
        ext_model fit;
        bool pass = false;
        st = ext_try_candidate(r, m0, &sc, x->o->alpha / (x->nfit + nlib), "probe", &fit, &pass);
        if (st == TB_OK) {
            pr->fitted = true;
            pr->p_value = fit.p_value;
            pr->reduction_pct = 100 * (1 - fit.heldout_rms_m / m0->heldout_rms_m);
            pr->passes = pass;
        }
    }
    ext_nu_restore(&m0->p, keep, (size_t)x->c->n);
    free(keep);
    return st;
}


int dz_extend(const dz_ext_ctx *x, tb_discovery *out, bool fold_answers, dz_params *final)
{
    tb_status st;
    dz_nuis *keep = ext_nu_save(&x->fitted[0], (size_t)x->c->n, &st);
    if (st) return st;
    ext_run *r = calloc(1, sizeof *r);
    if (!r) {
        free(keep);
        return tb_fail(TB_ERR_NOMEM, "discover: out of memory");
    }
    r->x = x;
    r->out = out;
    r->idx_a = malloc((size_t)x->c->n * sizeof *r->idx_a);
    r->idx_b = malloc((size_t)x->c->n * sizeof *r->idx_b);
    st = r->idx_a && r->idx_b ? TB_OK : tb_fail(TB_ERR_NOMEM, "discover: out of memory");
    if (st == TB_OK) seed_models(r);
    if (st == TB_OK) st = fit_probe(r);
    if (st == TB_OK) st = contest_leading(r);
    if (st == TB_OK && r->nsteps > 0) st = rescan_phases(r, 0);
    if (st == TB_OK) st = forward_steps(r);
    if (st == TB_OK) st = backward_check(r);
    if (st == TB_OK) st = listed_check(r);
    if (st == TB_OK) st = write_steps(r);
    if (st == TB_OK) ext_snap_use(r, &r->m[r->nsteps]); // the final model's own
    dz_nuis *pre = st == TB_OK ? ext_nu_save(&r->m[r->nsteps].p, (size_t)x->c->n, &st) : NULL; // before the folds move them
    if (x->o->verbose) fprintf(stderr, "discover: %d steps (%ld simulations)\n", r->nsteps, x->c->nsim);
    if (st == TB_OK && x->o->stability) st = ext_resample_stability(r, fold_answers);
    if (x->o->verbose) fprintf(stderr, "discover: stability over %d folds (%ld simulations)\n", out->n_resamples, x->c->nsim);
    if (st == TB_OK) *final = r->m[r->nsteps].p;
    if (st == TB_OK) st = settle_nuisances(r, keep, pre, final);
    if (st == TB_OK && r->snap_nomem) st = tb_fail(TB_ERR_NOMEM, "discover: out of memory for the nuisances' snapshots");
    free(keep);
    free(pre);
    free(r->idx_a);
    free(r->idx_b);
    ext_snap_free(r);
    free(r);
    return st;
}
