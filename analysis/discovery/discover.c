// Model discovery: fit the base model and each candidate effect to a
// campaign's trajectories, score them on training (AICc, BIC, nested F test
// with the effective sample size) and on held-out trials, and name the effect
// that the data support (tailbeat discover; docs/formats.md). This file is
// the outline; the stages live below it: trials.c (campaign, glitches,
// hold-outs), nuisance.c, candidates.c (the leading step), extend.c (further
// steps, backward check), resample.c (stability, subsets), output.c.
#include "tailbeat/discover.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "candidates.h"
#include "discover_int.h"
#include "edmd.h"
#include "extend.h"
#include "forecast.h"
#include "gsl_policy.h"
#include "nuisance.h"
#include "per_pattern.h"
#include "progress.h"
#include "resample.h"
#include "run.h"
#include "scores.h"
#include "tailbeat/subset.h"
#include "trials.h"

tb_discover_opts tb_discover_opts_default(void)
{
    tb_discover_opts o;
    memset(&o, 0, sizeof o);
    o.robot = tb_robot_default();
    o.model = tb_model_opts_default();
    o.fit_base = true;
    o.holdout = TB_HOLDOUT_REP;
    o.alpha = 0.01;
    o.min_gain_pct = 1;
    o.daicc_indist = 6;
    o.vif_max = 1e3;
    o.threads = 2;
    o.max_iter = 40;
    o.rtol = 1e-6;
    o.fixed_step_s = 0;
    o.max_duration_s = 60;
    o.effects_mask = ~0u;
    o.max_steps = TB_DEFAULT_STEPS;
    o.stability = true;
    o.per_pattern = true;
    o.laws = true;
    o.one_law = -1;
    return o;
}

void tb_discovery_free(tb_discovery *d)
{
    if (!d) return;
    free(d->trials);
    d->trials = NULL;
    free(d->design);
    d->design = NULL;
    free(d->per_pattern.p);
    d->per_pattern.p = NULL;
    d->per_pattern.n = 0;
}

static tb_status start_run(discovery_run *r, const tb_manifest *man, const tb_discover_opts *opts, tb_discovery *out)
{
    memset(r, 0, sizeof *r);
    r->t0 = dz_now_s();
    r->man = man;
    r->o = opts;
    r->out = out;
    memset(out, 0, sizeof *out);
    for (int e = 0; e < TB_EFFECT_COUNT; e++) out->cand[e].physical = true; // until a fit says otherwise
    dz_progress_start(&r->pg, r->o->progress);
    tb_gsl_errors_as_values();
    if (!man || man->n == 0) return tb_fail(TB_ERR_INPUT, "discover: the manifest has no usable trials");
    if (r->o->subset[0] && tb_subset_parse(r->o->subset)) return TB_ERR_INPUT;
    for (int k = 0; k < r->o->n_check_subsets; k++)
        if (tb_subset_parse(r->o->check_subset[k])) return TB_ERR_INPUT;
    if (r->o->probe[0] && tb_step_parse(r->o->probe)) return TB_ERR_INPUT;
    return tb_robot_validate(&r->o->robot, "discover: robot");
}

// Further steps after the leading effect, the backward check and the
// resampled stability (extend.c, resample.c).
static tb_status extend_model(discovery_run *r)
{
    dz_ext_ctx x = {.c = &r->c, .man = r->man, .o = r->o, .train = r->train, .test = r->test, .ntrain = r->ntrain,
                    .ntest = r->ntest, .by_pattern = r->mode == TB_HOLDOUT_PATTERN, .nb = r->nb, .nfit = r->nfit,
                    .fitted = r->fitted, .nfixed = r->nfixed, .pg = &r->pg, .final_nu = dz_nu_block(&r->nus, DZ_NU_EXTENDED),
                    .final_nu_se = dz_se_block(&r->nus, DZ_NU_EXTENDED)};
    for (int i = 0; i < DZ_LAW_COEFS && r->nb == 0; i++)
        x.law_held[i] = r->o->law_held[i] || (r->o->fit_base && r->out->ident.done && r->out->ident.p[i].determined);
    tb_subset_answer *all = dz_subset_answer_add(r->out, "all");
    // The folds answer for the leading cause unless subsets are declared.
    tb_status st = dz_extend(&x, r->out, r->o->n_check_subsets == 0, &r->extended);
    snprintf(all->effect, sizeof all->effect, "%s", dz_step_name(r->out, 0));
    if (r->out->n_steps > 0) all->reduction_pct = r->out->steps[0].reduction_pct;
    return st;
}

static tb_status discover_run(const tb_manifest *man, const tb_discover_opts *o, tb_discovery *out);

void tb_discovery_stage_failed(tb_discovery *out, const char *stage, tb_status st)
{
    if (st == TB_OK || out->failed_stage[0]) return;
    snprintf(out->failed_stage, sizeof out->failed_stage, "%s", stage);
    snprintf(out->failed_error, sizeof out->failed_error, "%s", tb_last_error()[0] ? tb_last_error() : tb_status_str(st));
    out->failed_status = st;
}

// The leading cause on each declared subset: the subset's own discovery
// (resample.c says from where) through the same pipeline as the whole set.
static void check_subsets(discovery_run *r)
{
    tb_discovery *out = r->out;
    for (int k = 0; k < r->o->n_check_subsets; k++) {
        tb_discover_opts so = dz_subset_opts(r->o, k, out, dz_robot_with(&r->c.robot, &r->c.model, &r->fitted[0]), r->nb);
        dz_progress_fit(&r->pg, "subsets", so.subset);
        if (so.verbose) fprintf(stderr, "discover: subset %s, from the whole set's base model:\n", so.subset);
        tb_subset_answer *a = dz_subset_answer_add(out, so.subset);
        tb_discovery d;
        tb_status st = discover_run(r->man, &so, &d);
        dz_subset_record(a, st, &d, so.probe);
        if (st == TB_OK) tb_discovery_free(&d);
    }
}

static void end_run(discovery_run *r, tb_status st)
{
    dz_progress_end(&r->pg);
    dz_campaign_free(&r->c);
    dz_nu_free(&r->nus);
    free(r->train);
    free(r->test);
    if (st) tb_discovery_free(r->out);
}

// One discovery on the trials that `o` selects: the whole set's, or a
// declared subset's (check_subsets).
static tb_status discover_run(const tb_manifest *man, const tb_discover_opts *o, tb_discovery *out)
{
    discovery_run r;
    dz_convergence conv = {0};
    tb_status st = start_run(&r, man, o, out);
    r.c.conv = &conv;
    if (st == TB_OK) st = dz_load_campaign(&r);
    if (st == TB_OK) dz_fc_setup(&r.c, o->forecast_from_s);
    r.c.forecast_decides = o->forecast_decides;
    if (st == TB_OK) st = dz_choose_heldout(&r);
    if (st == TB_OK) st = dz_check_campaign_size(&r);
    r.c.fit_kind = TB_FIT_KIND_BASE;
    if (st == TB_OK) st = dz_fit_base_model(&r);
    r.c.fit_kind = TB_FIT_KIND_CANDIDATE;
    if (st == TB_OK) st = dz_fit_candidates(&r);
    if (st == TB_OK) st = dz_heldout_errors(&r);
    if (st == TB_OK) dz_score_candidates(&r);
    if (st == TB_OK) st = dz_settle_candidates(&r);
    if (st == TB_OK) dz_select_effect(&r);
    r.c.fit_kind = TB_FIT_KIND_STEP;
    if (st == TB_OK) st = extend_model(&r);
    r.c.fit_kind = TB_FIT_KIND_OTHER;
    if (st == TB_OK) {
        out->model_robot = dz_robot_with(&r.c.robot, &r.c.model, &r.extended);
        out->model = r.c.model;
        out->model.fx = r.extended.fx;
        for (int i = 0; i < DZ_LAW_COEFS; i++) // the laws, which discovery applies to its coefficients itself
            for (int f = 0; f < DZ_LAW_FACTORS; f++)
                if (r.extended.law[i][f] != 0 && out->model.fx.nlaws < TB_MAX_LAWS)
                    out->model.fx.law[out->model.fx.nlaws++] =
                        (tb_law){.coef = (tb_law_coef)i, .factor = (tb_law_factor)f, .c1 = r.extended.law[i][f]};
        out->model.servo_periodic = out->model.servo_from_rest = false;
    }
    // The answer is complete here. What follows describes it: a stage that
    // fails is recorded (tb_discovery_stage_failed) and the others still run.
    if (st == TB_OK) check_subsets(&r);
    if (st == TB_OK) dz_judge_leading(out);
    // The data-driven yardstick on the same split (EDMD, edmd.c).
    if (st == TB_OK) dz_yardstick(&r.c, man, r.mode == TB_HOLDOUT_PATTERN, &out->yardstick);
    // The forecast beside the held-out score (forecast.c), with its yardsticks.
    if (st == TB_OK) dz_fc_summary(&r.c, r.test, r.ntest, r.mode == TB_HOLDOUT_PATTERN, &r.extended, out);
    if (st == TB_OK)
        tb_discovery_stage_failed(out, "residual analysis", dz_residual_analysis(&r.c, man, &r.fitted[0], &r.extended, out, r.o->plot_dir));
    if (st == TB_OK) dz_report_nuisances(&r.c, &r.extended, out);
    // The coefficients pattern by pattern, a diagnostic beside the answer (per_pattern.c).
    // Those the base fit fits; for an unknown robot whose C_D is undetermined
    // (the later fits then hold its whole body) those its identification determines.
    bool pp_fit[TB_BASE_NPARAMS];
    for (int i = 0; i < TB_BASE_NPARAMS; i++)
        pp_fit[i] = r.nb > 0 ? i < r.nb : out->ident.done && o->fit_base && out->ident.p[i].determined;
    if (st == TB_OK && o->per_pattern)
        tb_discovery_stage_failed(out, "coefficients per pattern", dz_per_pattern(&r.c, pp_fit, &r.extended, o, &r.pg, &out->per_pattern));
    if (st == TB_OK) {
        out->simulations = r.c.nsim;
        out->fits = conv.fits;
        out->fits_converged = conv.converged;
        out->fits_at_cap = conv.at_cap;
        out->fits_on_bound = conv.on_bound;
        for (int k = 0; k < TB_FIT_KINDS; k++)
            for (int q = 0; q < 3; q++) out->fits_by_kind[k][q] = conv.by_kind[k][q];
        out->elapsed_s = dz_now_s() - r.t0;
    }
    end_run(&r, st);
    return st;
}

tb_status tb_discover(const tb_manifest *man, const tb_discover_opts *opts, tb_discovery *out)
{
    const tb_discover_opts def = tb_discover_opts_default();
    return discover_run(man, opts ? opts : &def, out);
}
