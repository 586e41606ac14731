// The leading step of discovery: the base model fitted to the training
// trials, every listed effect fitted with it from two starts, their held-out
// errors, their scores (AICc, BIC, nested F and likelihood-ratio tests) and
// the named effect.
#include "candidates.h"

#include <gsl/gsl_cdf.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "effects.h"
#include "identifiability.h"
#include "progress.h"
#include "run.h"
#include "scores.h"

static bool near_nominal(const dz_params *a, const dz_params *b)
{
    return fabs(a->cd / b->cd - 1) < 0.05 && fabs(a->kd / b->kd - 1) < 0.05 && fabs(a->cl / b->cl - 1) < 0.05 &&
           fabs(a->tail_d / b->tail_d - 1) < 0.05;
}

// The free parameters of candidate e: the fitted base coefficients, then e's.
static void candidate_desc(const discovery_run *r, tb_effect_id e, dz_pdesc *d, int *np)
{
    *np = 0;
    dz_desc_add_base(r->nb, d, np);
    dz_desc_add_effect(e, d, np);
}

// The paper's model in the variant mo, for the base model's description.
static const char *variant_desc(const tb_model_opts *mo, char *buf, size_t cap)
{
    snprintf(buf, cap, "paper model (13)-(24)%s, %s, %s", mo->body_motion ? "" : " with the tail force (27)",
             mo->drag == TB_DRAG_ADAPTED ? "bias-adapted drag (29)-(30)" : "constant drag",
             mo->lift == TB_LIFT_BIAS ? "lift (31)" : "lift (20)");
    return buf;
}

static bool default_variant(const tb_model_opts *mo)
{
    return mo->drag == TB_DRAG_FIXED && mo->lift == TB_LIFT_BETA && mo->body_motion;
}

// The base model with the robot's coefficients as given.
static void not_refitted(const tb_model_opts *mo, char *buf, size_t cap)
{
    char vd[128];
    if (default_variant(mo)) snprintf(buf, cap, "paper model (13)-(24) with the robot's coefficients (not refitted)");
    else snprintf(buf, cap, "%s, with the robot's coefficients (not refitted)", variant_desc(mo, vd, sizeof vd));
}

// A robot of unknown mass (identifiability.c): C_D, K_D, C_Lbeta, the tail's
// depth and length, m2/m1 and J3/m1 fitted, the undetermined held at the
// full fit's values. The candidates and the extension then refit C_D, K_D,
// C_Lbeta and d when all four are determined (else none), from the
// identified robot: its mass ratios and tail length stay as identified.
// The base model's fit into the base candidate: coefficients with their SEs
// (se), its residual figures and the observations they were taken over.
static void store_base(tb_discovery *out, const dz_params *base, const double *se, const dz_fit_result *fr)
{
    tb_candidate *cb = &out->cand[TB_EFFECT_NONE];
    dz_base_values(base, cb->base);
    memcpy(cb->base_se, se, TB_BASE_NPARAMS * sizeof *se);
    cb->rss_m2 = fr->rss;
    cb->rho1 = fr->rho1;
    cb->n_eff = fr->n_eff;
    cb->iterations = fr->iterations;
    cb->converged = fr->converged;
    cb->decrement = fr->iterations > 0 ? fr->decrement : NAN;
    out->n_obs = fr->nobs;
}

static tb_status fit_unknown_robot(discovery_run *r, dz_params *base)
{
    tb_discovery *out = r->out;
    dz_pdesc dfree[DZ_MAXP];
    int nfree;
    dz_fit_result fr;
    char vd[128];
    dz_progress_fit(&r->pg, "step 1", "base model (unknown robot)");
    tb_status st = dz_fit_unknown_robot(&r->c, r->train, r->ntrain, base, r->o->max_iter, dfree, &nfree, &out->ident, &fr);
    if (st) return st;
    if (r->o->verbose) fprintf(stderr, "discover: unknown robot: %s\n", out->ident.summary);
    r->nb = 4;
    for (int i = 0; i < 4; i++) r->nb = out->ident.p[i].determined ? r->nb : 0;
    if (nfree == 0) { // nothing determined: the paper's robot, scored
        size_t ns;
        if ((st = dz_score(&r->c, r->train, r->ntrain, base, &fr.rss, &ns, &fr.rho1))) return st;
        fr.nobs = 2 * ns;
        fr.n_eff = dz_n_eff(fr.nobs, fr.rho1, 3 * r->ntrain);
        fr.iterations = 0;
        fr.converged = false; // (no fit ran)
    }
    double se[TB_BASE_NPARAMS];
    for (int i = 0; i < TB_BASE_NPARAMS; i++) se[i] = out->ident.p[i].se;
    store_base(out, base, se, &fr);
    snprintf(out->base_desc, sizeof out->base_desc,
             "%s; a robot of unknown mass: of C_D, K_D, C_Lbeta, the "
             "tail's depth and length, m2/m1 and J3/m1, the %d the data determine fitted to the training trials, the "
             "others held at the full fit's values (see identifiability)", variant_desc(&r->c.model, vd, sizeof vd), nfree);
    r->nominal = *base; // no second start from the paper's robot, which this one is not
    return TB_OK;
}

// The base model: the paper's model with C_D, K_D, C_Lbeta (and the tail
// depth) fitted to the training trials, or the robot's coefficients as given.
// An unknown robot's coefficients are fitted in log coordinates
// (dz_pdesc.logc), where the valleys along which thrust and drag, or lift
// and yaw drag, trade against each other are nearly straight, and its
// identification takes the Jacobian every later fit takes (sensitivities by
// default): on the 72 real trials and on the data x (1 +- 1e-9) it ends at
// RSS 0.0922 and 0.0930 m^2, the coefficients within 0.22 SE; with forward
// differences at 0.0890 and 0.0894, but C_D at 0.0094 in one and on its
// floor in the other, and the rest up to 1 SE apart. A known robot's base
// fit keeps its values as coordinates and forward differences of step 0.01
// at adaptive steps, where exact derivatives follow the integrator's
// ripples into another valley: on a synthetic real-shaped campaign with a
// hidden surge term, sensitivities in log coordinates ended with C_Lbeta at
// 31 (1.04 mm RMS), forward differences at 1.09 (0.93 mm, 0.91 of noise),
// and log coordinates there moved two of test_regime.c's answers
// (docs/design.md). At fixed steps (--step) the objective is smooth and
// both take the exact derivatives.
tb_status dz_fit_base_model(discovery_run *r)
{
    const tb_discover_opts *o = r->o;
    tb_discovery *out = r->out;
    dz_params base = {.tail_d = o->robot.tail_depth_m, .fx = tb_effects_none()};
    dz_robot_coefs(&o->robot, &o->model, &base.cd, &base.kd, &base.cl);
    r->nominal = base;
    r->nb = o->fit_base ? (o->fit_tail_depth ? 4 : 3) : 0;
    tb_candidate *cb = &out->cand[TB_EFFECT_NONE];
    cb->effect = TB_EFFECT_NONE;
    cb->identifiable = true;
    tb_status st;
    if ((st = dz_nu_init(&r->nus, &r->c))) return st;
    dz_nu_attach(&r->nus, TB_EFFECT_NONE, &base, &base);
    dz_describe_nuisances(&r->c, out);
    int n_nuis = dz_count_nuis(&r->c, r->train, r->ntrain, &base);
    out->n_nuisances = n_nuis;
    if (o->fit_base && o->unknown_robot) {
        if ((st = fit_unknown_robot(r, &base))) return st;
    } else if (o->fit_base || n_nuis > 0) {
        dz_pdesc d[DZ_MAXP];
        int np;
        candidate_desc(r, TB_EFFECT_NONE, d, &np);
        dz_fit_result fr;
        char vd[128];
        dz_progress_fit(&r->pg, "step 1", "base model");
        // Forward differences at adaptive steps (above).
        const bool jac_fd = r->c.jac_fd;
        r->c.jac_fd = r->c.hmax > 0 ? jac_fd : true;
        st = dz_fit_base(&r->c, r->train, r->ntrain, &base, np, d, o->max_iter, &fr);
        r->c.jac_fd = jac_fd;
        if (st) return st;
        double se[TB_BASE_NPARAMS];
        for (int i = 0; i < TB_BASE_NPARAMS; i++) se[i] = i < r->nb ? fr.se[i] : 0;
        store_base(out, &base, se, &fr);
        snprintf(out->base_desc, sizeof out->base_desc,
                 "%s; C_D, K_D, C_Lbeta%s fitted to the training trials", variant_desc(&r->c.model, vd, sizeof vd),
                 r->nb == 4 ? " and the tail depth (the robot's masses are unknown)" : "");
        if (!o->fit_base) // the trials' nuisances only
            not_refitted(&r->c.model, out->base_desc, sizeof out->base_desc);
    } else {
        size_t ns;
        if ((st = dz_score(&r->c, r->train, r->ntrain, &base, &cb->rss_m2, &ns, &cb->rho1))) return st;
        out->n_obs = 2 * ns;
        cb->n_eff = dz_n_eff(out->n_obs, cb->rho1, 3 * r->ntrain);
        dz_base_values(&base, cb->base);
        for (int i = 0; i < TB_BASE_NPARAMS; i++) cb->base_se[i] = 0;
        not_refitted(&r->c.model, out->base_desc, sizeof out->base_desc);
    }
    cb->fitted = true;
    cb->k = (o->unknown_robot && o->fit_base ? dz_ident_nfitted(&out->ident) : r->nb) + 1 + n_nuis;
    r->fitted[TB_EFFECT_NONE] = base;
    if (o->verbose)
        fprintf(stderr, "discover: base model: RMS %.2f mm (noise %.2f mm), C_D %.4g K_D %.4g C_Lb %.4g (%.1f s)\n",
                1e3 * sqrt(cb->rss_m2 / (double)out->n_obs), 1e3 * out->noise_m, base.cd, base.kd, base.cl,
                dz_now_s() - r->t0);
    return TB_OK;
}

// A fit of base + e that ends above the base model it extends lost its way
// from the effect's start: it is refitted from the base model itself, e at its "off" value (inside its bound), from where it
// can only go down, and the better kept.
static tb_status refit_from_base(discovery_run *r, tb_effect_id e, bool hold, int np, const dz_pdesc *d, dz_params *p,
                                 dz_fit_result *fr)
{
    const dz_params *base = &r->fitted[TB_EFFECT_NONE];
    if (!(fr->rss > r->out->cand[TB_EFFECT_NONE].rss_m2)) return TB_OK;
    dz_params p0 = *base;
    dz_effect_off(e, &p0);
    for (int i = 0; i < tb_effect_nparams(e); i++) {
        const dz_pdesc *pd = dz_effect_pdesc(e, i);
        double *v = (double *)((char *)&p0 + pd->off);
        if (isfinite(pd->lo) && *v <= pd->lo) *v = pd->lo + 0.01 * pd->scale;
    }
    if (hold) dz_effect_hold_last(e, &p0);
    dz_nu_attach(&r->nus, TB_EFFECT_COUNT, base, &p0); // scratch nuisances, from the base model's
    dz_fit_result fr0;
    tb_status st = dz_fit(&r->c, r->train, r->ntrain, &p0, np, d, r->o->max_iter, &fr0);
    if (st) return st;
    if (r->o->verbose)
        fprintf(stderr, "discover: %-12s ended above the base model (RMS %.3f mm); refitted from it: %.3f mm\n",
                tb_effect_name(e), 1e3 * sqrt(fr->rss / (double)fr->nobs), 1e3 * sqrt(fr0.rss / (double)fr0.nobs));
    if (fr0.rss < fr->rss) {
        *p = p0;
        dz_nu_attach(&r->nus, e, &p0, p);
        *fr = fr0;
    }
    return TB_OK;
}

// A time base whose cost has more than one valley (dz_timebase_scan)
// starts from the valley where a few iterations of its fit end lowest; its
// own nuisances start from the base model's all the same. (A scorecard
// campaign of late windows with recorded phases, scale 1.022: the fit from
// 1 ended at 0.988, from the scan's second valley at 1.022.)
static tb_status timebase_start(discovery_run *r, int np, const dz_pdesc *d, dz_params *p)
{
    double lo, hi, starts[DZ_TIMEBASE_STARTS_MAX];
    int ns = 0, ngrid = 0;
    if (!dz_effect_range(TB_EFFECT_TIMEBASE, 0, &lo, &hi)) return TB_OK;
    tb_status st = dz_timebase_scan(&r->c, r->train, r->ntrain, lo, hi, p, starts, DZ_TIMEBASE_STARTS, &ns, &ngrid);
    if (st || ns == 0) return st;
    const dz_params *base = &r->fitted[TB_EFFECT_NONE];
    double best_rss = INFINITY, best = starts[0];
    // A multi-start's trial fits choose a start and are not counted (as the
    // phase scan's refinements): the fit from the start they choose is.
    dz_convergence *conv = r->c.conv;
    r->c.conv = NULL;
    for (int k = 0; k < ns && ns > 1 && st == TB_OK; k++) { // one valley: its lowest point
        dz_params q = *p;
        q.fx.timebase_scale = starts[k];
        dz_nu_attach(&r->nus, TB_EFFECT_COUNT, base, &q); // scratch nuisances
        dz_fit_result fr;
        if ((st = dz_fit(&r->c, r->train, r->ntrain, &q, np, d, DZ_TIMEBASE_START_ITER, &fr))) break;
        if (fr.rss < best_rss) {
            best_rss = fr.rss;
            best = q.fx.timebase_scale;
        }
    }
    r->c.conv = conv;
    if (st) return st;
    if (r->o->verbose)
        fprintf(stderr, "discover: timebase     %d valleys of the scale over %d points of %g to %g; the fit starts at %.5g\n",
                ns, ngrid, lo, hi, best);
    p->fx.timebase_scale = best;
    return TB_OK;
}

// Fits base + effect e on the training trials from two starts: the fitted
// base model, and the robot's own coefficients (the base fit may have bent
// its coefficients to mimic the effect, a poor start for the extended model).
// (With `hold`, the effect's last parameter is held at its "off" value and
// only the others are fitted.)
static tb_status fit_two_starts(discovery_run *r, tb_effect_id e, bool hold, dz_params *p, dz_fit_result *fr)
{
    const dz_params *base = &r->fitted[TB_EFFECT_NONE];
    dz_pdesc d[DZ_MAXP];
    int np;
    candidate_desc(r, e, d, &np);
    *p = *base;
    dz_effect_start(e, p);
    if (hold) dz_effect_hold_last(e, p);
    dz_nu_attach(&r->nus, e, base, p);
    r->nfixed[e] = hold ? 1 : 0;
    np -= r->nfixed[e];
    tb_status st = e == TB_EFFECT_TIMEBASE ? timebase_start(r, np, d, p) : TB_OK;
    if (st) return st;
    st = dz_fit(&r->c, r->train, r->ntrain, p, np, d, r->o->max_iter, fr);
    if (st) return st;
    // A fit already at the measurement noise needs no second start. The
    // margin is tight: in short windows at real-track noise (about 1 mm) a
    // fit in the wrong basin of C_Lbeta sits only 3 % above the noise. Nor
    // is a fit that disagrees with the trials' measured starts: in a
    // real-shaped campaign with measured columns, a base model bent to mimic
    // a current pulls the initial velocities 4 SD from their measurements,
    // and the current from this start stays there.
    bool at_noise = fr->rss / (double)fr->nobs < pow(1.01 * r->out->noise_m, 2) && dz_priors_agree(&r->c, fr);
    if ((st = refit_from_base(r, e, hold, np, d, p, fr))) return st;
    if (!r->o->fit_base || near_nominal(base, &r->nominal) || at_noise) return TB_OK;
    // A few iterations show whether this start leads anywhere better; only
    // then is it carried to convergence.
    dz_params p2 = r->nominal;
    dz_effect_start(e, &p2);
    if (hold) dz_effect_hold_last(e, &p2);
    dz_nu_attach(&r->nus, TB_EFFECT_COUNT, base, &p2); // scratch nuisances
    dz_fit_result fr2;
    if ((st = dz_fit(&r->c, r->train, r->ntrain, &p2, np, d, 5, &fr2))) return st;
    // A first start that disagrees with the measured starts is suspect
    // enough for the second to be carried to convergence anyway.
    if ((fr2.rss < 0.97 * fr->rss || !dz_priors_agree(&r->c, fr)) && (st = dz_fit(&r->c, r->train, r->ntrain, &p2, np, d, r->o->max_iter, &fr2))) return st;
    if (fr2.rss < fr->rss) {
        *p = p2;
        dz_nu_attach(&r->nus, e, &p2, p);
        *fr = fr2;
    }
    return TB_OK;
}

// Whether parameter i of candidate e is confounded with the other fitted
// parameters (dz_param_confounded).
static bool confounded(const tb_candidate *ca, tb_effect_id e, int i, double vif_max)
{
    return dz_param_confounded(ca->params[i], ca->params_se[i], ca->vif[i], dz_effect_off_value(e, i), vif_max);
}

// Copies a fit into candidate e and judges whether every parameter is
// determined (see confounded).
static void store_candidate(discovery_run *r, tb_effect_id e, const dz_params *p, const dz_fit_result *fr)
{
    tb_candidate *ca = &r->out->cand[e];
    const int nb = r->nb;
    dz_base_values(p, ca->base);
    for (int i = 0; i < TB_BASE_NPARAMS; i++) ca->base_se[i] = i < nb ? fr->se[i] : 0;
    const int nfixed = r->nfixed[e];
    double held[TB_EFFECT_MAX_PARAMS];
    tb_effect_get(e, &p->fx, held);
    for (int i = 0; i < ca->np; i++) {
        bool fixed = i >= ca->np - nfixed;
        ca->params[i] = fixed ? held[i] : fr->value[nb + i];
        ca->params_se[i] = fixed ? NAN : fr->se[nb + i];
        ca->vif[i] = fixed ? 1 : fr->vif[nb + i];
    }
    ca->rss_m2 = fr->rss;
    ca->rho1 = fr->rho1;
    ca->n_eff = fr->n_eff;
    ca->iterations = fr->iterations;
    ca->converged = fr->converged;
    ca->at_cap = fr->at_cap;
    ca->decrement = fr->decrement;
    ca->k = nb + ca->np - nfixed + 1 + fr->n_nuis;
    ca->fitted = true;
    r->fitted[e] = *p;
    r->nfit++;
    for (int i = 0; i < ca->np; i++)
        if (confounded(ca, e, i, r->o->vif_max)) {
            // A parameter that ends on its bound (a drag of 0) has a zero
            // column there (the reflected central difference): not a
            // confusion with the others, but none of the effect shown.
            const dz_pdesc *pd = dz_effect_pdesc(e, i);
            const bool on_bound = isfinite(pd->lo) && fabs(ca->params[i] - pd->lo) <= 1e-3 * pd->scale;
            ca->identifiable = false;
            if (on_bound)
                snprintf(ca->reason, sizeof ca->reason, "parameter %s ends on its bound (%g): the campaign shows none "
                         "of this effect", pd->name, pd->lo);
            else
                snprintf(ca->reason, sizeof ca->reason,
                         "parameter %s is confounded with the other fitted parameters (variance inflation %.3g): the "
                         "campaign cannot separate it", pd->name, ca->vif[i]);
        }
    const dz_phys_context ctx = {.speed_mps = r->c.speed_mps, .bias_max_rad = r->c.bias_max_rad};
    char why[200];
    ca->physical = dz_effect_physical(e, p, &ctx, why, sizeof why);
    if (!ca->physical && ca->identifiable)
        snprintf(ca->reason, sizeof ca->reason, "not this effect: %s (another force with its shape; the term library "
                 "is screened instead)", why);
}

// Fits and stores candidate e. With the tail-beat phase of every training
// trial fitted, the tail's phase lag is a shift of every phase: it is held at
// 0 and only the gain is fitted. A correction parameter that the campaign
// cannot separate from the others (aoa_drag's kd1) is held at 0 in a refit,
// so that the effect is judged on what the data determine, not dropped: a
// rival would otherwise take the credit for it.
static tb_status fit_effect(discovery_run *r, tb_effect_id e, dz_params *p, dz_fit_result *fr)
{
    tb_candidate *ca = &r->out->cand[e];
    bool hold = e == TB_EFFECT_TAIL_FLEX && r->fitted[0].nu && dz_phases_all_free(&r->c, r->train, r->ntrain);
    tb_status st = fit_two_starts(r, e, hold, p, fr);
    if (st) return st;
    store_candidate(r, e, p, fr);
    if (hold) {
        if (ca->identifiable)
            snprintf(ca->reason, sizeof ca->reason, "lag held at 0: with the tail-beat phase of every trial fitted, a "
                     "phase lag of the tail is the same as a shift of every phase; only the gain is fitted");
        return TB_OK;
    }
    const int last = ca->np - 1;
    if (ca->identifiable || !dz_effect_can_hold_last(e) || !confounded(ca, e, last, r->o->vif_max)) return TB_OK;
    double vif = ca->vif[last];
    if ((st = fit_two_starts(r, e, true, p, fr))) return st;
    r->nfit--; // the same candidate, fitted again
    ca->identifiable = true;
    store_candidate(r, e, p, fr);
    if (ca->identifiable)
        snprintf(ca->reason, sizeof ca->reason, "%s held at 0: the campaign cannot separate it from the other fitted "
                 "parameters (variance inflation %.3g); only %s is fitted", dz_effect_pdesc(e, last)->name, vif,
                 dz_effect_pdesc(e, 0)->name);
    return TB_OK;
}

// Every candidate the options allow and the design can reveal, fitted with
// the base coefficients on the training trials.
tb_status dz_fit_candidates(discovery_run *r)
{
    const tb_discover_opts *o = r->o;
    for (int k = 1; k < TB_EFFECT_COUNT; k++) {
        const int e = o->reverse_order ? TB_EFFECT_COUNT - k : k;
        tb_candidate *ca = &r->out->cand[e];
        ca->effect = (tb_effect_id)e;
        ca->np = tb_effect_nparams((tb_effect_id)e);
        ca->f_stat = ca->p_value = ca->lr_p_value = NAN;
        ca->aicc = ca->bic = ca->heldout_rms_m = ca->reduction_pct = NAN;
        ca->refit_rms_m = ca->forecast_rms_m = NAN;
        if (!(o->effects_mask & (1u << e))) {
            snprintf(ca->reason, sizeof ca->reason, "not tried (excluded by the options)");
            ca->identifiable = true;
            continue;
        }
        ca->identifiable = dz_effect_identifiable(&r->c, r->train, r->ntrain, (tb_effect_id)e, ca->reason, sizeof ca->reason);
        if (!ca->identifiable) continue;
        dz_params p;
        dz_fit_result fr;
        dz_progress_expect(&r->pg, 2 * (TB_EFFECT_COUNT - k) + 2 * r->c.ngroups);
        dz_progress_fit(&r->pg, "step 1", tb_effect_name((tb_effect_id)e));
        tb_status st = fit_effect(r, (tb_effect_id)e, &p, &fr);
        if (st) return st;
        if (o->verbose)
            fprintf(stderr, "discover: %-12s RMS %.3f mm, %s = %.4g (%d iterations, %ld simulations, %.1f s)\n",
                    tb_effect_name((tb_effect_id)e), 1e3 * sqrt(fr.rss / (double)fr.nobs),
                    tb_effect_param_name((tb_effect_id)e, 0), ca->params[0], fr.iterations, r->c.nsim, dz_now_s() - r->t0);
    }
    return TB_OK;
}

// Leave one pattern out: every fitted candidate refitted (warm, from its
// full-data fit, fewer iterations) without each pattern in turn and scored on
// it; the errors are pooled. Afterwards every trial counts as training.
static tb_status heldout_by_pattern(discovery_run *r)
{
    dz_campaign *c = &r->c;
    double ss[TB_EFFECT_COUNT] = {0};
    size_t nn[TB_EFFECT_COUNT] = {0};
    dz_fc_acc acc[TB_EFFECT_COUNT] = {{0}};
    tb_status st = TB_OK;
    for (int g = 0; g < c->ngroups && st == TB_OK; g++) {
        int ntr = 0, nte = 0;
        for (int i = 0; i < c->n; i++) {
            if (c->tr[i].group == g) r->test[nte++] = i;
            else r->train[ntr++] = i;
        }
        for (int e = 0; e < TB_EFFECT_COUNT && st == TB_OK; e++) {
            if (!r->out->cand[e].fitted) continue;
            dz_params p = r->fitted[e];
            dz_nu_attach(&r->nus, TB_EFFECT_COUNT, &r->fitted[e], &p); // this fold's nuisances: scratch
            dz_pdesc d[DZ_MAXP];
            int np;
            candidate_desc(r, (tb_effect_id)e, d, &np);
            np -= r->nfixed[e];
            if (np > 0 || dz_count_nuis(c, r->train, ntr, &p) > 0) {
                dz_fit_result fr;
                if ((st = dz_fit(c, r->train, ntr, &p, np, d, r->o->max_iter / 3 + 3, &fr))) break;
            }
            double s;
            size_t n;
            st = dz_heldout_score(c, r->test, nte, &p, DZ_HELDOUT_ITER, &s, &n, &acc[e]);
            ss[e] += s;
            nn[e] += n;
        }
    }
    if (st) return st;
    for (int e = 0; e < TB_EFFECT_COUNT; e++)
        if (r->out->cand[e].fitted) {
            r->out->cand[e].heldout_rms_m = sqrt(ss[e] / (double)nn[e]);
            r->out->cand[e].refit_rms_m = dz_fc_rms(acc[e].ss_refit, acc[e].n_refit);
            r->out->cand[e].forecast_rms_m = dz_fc_rms(acc[e].ss_fc, acc[e].n_fc);
        }
    r->ntrain = c->n;
    for (int i = 0; i < c->n; i++) r->train[i] = i;
    r->ntest = 0;
    return TB_OK;
}

// Held-out RMS error of every fitted candidate.
static tb_status heldout_one(discovery_run *r, int e);

tb_status dz_heldout_errors(discovery_run *r)
{
    if (r->mode == TB_HOLDOUT_PATTERN) return heldout_by_pattern(r);
    for (int e = 0; e < TB_EFFECT_COUNT; e++) {
        if (!r->out->cand[e].fitted) continue;
        tb_status st = heldout_one(r, e);
        if (st) return st;
    }
    return TB_OK;
}

// AICc and BIC with a common effective sample size (from the whitest,
// lowest-RSS fit), the nested F and likelihood-ratio tests against the base
// model with each candidate's own effective sample size, and the held-out
// reduction.
void dz_score_candidates(discovery_run *r)
{
    tb_discovery *out = r->out;
    int best_rss = 0;
    for (int e = 1; e < TB_EFFECT_COUNT; e++)
        if (out->cand[e].fitted && out->cand[e].rss_m2 < out->cand[best_rss].rss_m2) best_rss = e;
    double ne = out->cand[best_rss].n_eff;
    out->n_eff_common = ne;
    double nobs = (double)out->n_obs;
    const tb_candidate *b0 = &out->cand[0];
    for (int e = 0; e < TB_EFFECT_COUNT; e++) {
        tb_candidate *ca = &out->cand[e];
        if (!ca->fitted) continue;
        double k = ca->k;
        ca->rms_m = sqrt(ca->rss_m2 / nobs);
        ca->aicc = dz_aicc(ca->rss_m2, nobs, ne, k);
        ca->bic = ne * log(ca->rss_m2 / nobs) + k * log(ne);
        if (e == 0) continue;
        // Nested F test with the candidate's own effective sample size.
        ca->p_value = dz_nested_p(b0->rss_m2, ca->rss_m2, nobs, ca->n_eff, ca->np, ca->k - 1, r->ntrain, &ca->f_stat);
        double drss = b0->rss_m2 - ca->rss_m2;
        double lr = drss > 0 ? ca->n_eff * log(b0->rss_m2 / ca->rss_m2) : 0;
        ca->lr_p_value = gsl_cdf_chisq_Q(lr, ca->np);
        ca->reduction_pct = 100 * (1 - ca->heldout_rms_m / b0->heldout_rms_m);
        ca->significant = ca->p_value < r->o->alpha / (r->nfit > 0 ? r->nfit : 1);
        ca->improves = ca->reduction_pct >= r->o->min_gain_pct;
    }
    out->cand[0].reduction_pct = 0;
}

static bool supported(const tb_candidate *ca)
{
    return ca->fitted && ca->identifiable && ca->physical && ca->significant && ca->improves;
}

// Candidate e's held-out error, its whole-trial refit and its forecast.
static tb_status heldout_one(discovery_run *r, int e)
{
    tb_candidate *ca = &r->out->cand[e];
    double s;
    size_t n;
    dz_fc_acc acc = {0};
    tb_status st = dz_heldout_score(&r->c, r->test, r->ntest, &r->fitted[e], DZ_HELDOUT_ITER, &s, &n, &acc);
    if (st) return st;
    ca->heldout_rms_m = sqrt(s / (double)n);
    ca->refit_rms_m = dz_fc_rms(acc.ss_refit, acc.n_refit);
    ca->forecast_rms_m = dz_fc_rms(acc.ss_fc, acc.n_fc);
    return TB_OK;
}

tb_status dz_settle_candidates(discovery_run *r)
{
    if (r->mode == TB_HOLDOUT_PATTERN) return TB_OK; // (held out pattern by pattern, from refits of their own)
    tb_discovery *out = r->out;
    bool done[TB_EFFECT_COUNT] = {false};
    for (int round = 0; round < TB_EFFECT_COUNT; round++) {
        int best = 0, next = 0;
        for (int e = 1; e < TB_EFFECT_COUNT; e++)
            if (supported(&out->cand[e]) && (best == 0 || out->cand[e].aicc < out->cand[best].aicc)) best = e;
        if (!best) return TB_OK;
        const tb_candidate *cb = &out->cand[best];
        for (int e = 1; e < TB_EFFECT_COUNT; e++) {
            const tb_candidate *ca = &out->cand[e];
            if (supported(ca) && !done[e] && !ca->converged && isfinite(ca->decrement) &&
                (next == 0 || ca->aicc < out->cand[next].aicc) &&
                dz_within_reach(ca->aicc, false, ca->decrement, cb->aicc, cb->converged, cb->decrement, r->o->daicc_indist))
                next = e;
        }
        if (!next) return TB_OK;
        done[next] = true;
        tb_candidate *ca = &out->cand[next];
        dz_pdesc d[DZ_MAXP];
        int np;
        candidate_desc(r, (tb_effect_id)next, d, &np);
        np -= r->nfixed[next];
        dz_params p = r->fitted[next];
        dz_fit_result fr = {.iterations = ca->iterations, .converged = false, .at_cap = ca->at_cap}; // its counted record
        dz_progress_fit(&r->pg, "step 1", tb_effect_name((tb_effect_id)next));
        tb_status st = dz_fit_more(&r->c, r->train, r->ntrain, &p, np, d, r->o->max_iter, &fr);
        if (st) return st;
        r->nfit--; // the same candidate, stored again
        store_candidate(r, (tb_effect_id)next, &p, &fr);
        // Scored held out again, in place of its first scoring, whose fits
        // stay counted: one scoring per candidate.
        dz_convergence *conv = r->c.conv;
        r->c.conv = NULL;
        st = heldout_one(r, next);
        r->c.conv = conv;
        if (st) return st;
        dz_score_candidates(r);
        if (r->o->verbose)
            fprintf(stderr, "discover: %-12s fitted on to settle the leading step: RMS %.3f mm, p %.3g, held-out %.3f mm "
                    "(%d iterations, %s %.2g)\n", tb_effect_name((tb_effect_id)next), 1e3 * ca->rms_m, ca->p_value,
                    1e3 * ca->heldout_rms_m, ca->iterations, ca->converged ? "converged, decrement" : "decrement", ca->decrement);
    }
    return TB_OK;
}

// Names the supported candidate (significant, held-out improvement,
// identifiable) with the best AICc, and the ones within daicc_indist of it.
void dz_select_effect(discovery_run *r)
{
    tb_discovery *out = r->out;
    int best = 0;
    for (int e = 1; e < TB_EFFECT_COUNT; e++)
        if (supported(&out->cand[e]) && (best == 0 || out->cand[e].aicc < out->cand[best].aicc)) best = e;
    out->effect = (tb_effect_id)best;
    if (!best) return;
    for (int e = 1; e < TB_EFFECT_COUNT; e++)
        if (e != best && supported(&out->cand[e]) && out->cand[e].aicc - out->cand[best].aicc < r->o->daicc_indist)
            out->indist[e] = out->indist[best] = true;
}

