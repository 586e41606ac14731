// Discovery's outputs: the result JSON of docs/formats.md and the
// per-trial residual table.
#include "tailbeat/discover.h"

#include <math.h>
#include <stdio.h>

#include "design_int.h"
#include "edmd.h"
#include "effects.h"
#include "identifiability.h"
#include "json.h"
#include "outfile.h"

// A step fitted on the side (tb_probe): its tests against the base model.
static void json_probe(tb_json *j, const char *key, const tb_probe *pr)
{
    tb_json_obj(j, key);
    tb_json_str(j, "step", pr->name);
    tb_json_bool(j, "fitted", pr->fitted);
    if (pr->reason[0]) tb_json_str(j, "reason", pr->reason);
    tb_json_num(j, "p_value", pr->p_value);
    tb_json_num(j, "reduction_pct", pr->reduction_pct);
    tb_json_bool(j, "passes", pr->passes);
    tb_json_end(j, '}');
}

static void json_params(tb_json *j, const char *key, const tb_candidate *ca, bool se)
{
    tb_json_obj(j, key);
    for (int i = 0; i < ca->np; i++) tb_json_num(j, tb_effect_param_name(ca->effect, i), se ? ca->params_se[i] : ca->params[i]);
    tb_json_end(j, '}');
}

static void json_base(tb_json *j, const char *key, const tb_candidate *ca)
{
    tb_json_obj(j, key);
    for (int i = 0; i < TB_BASE_NPARAMS; i++) tb_json_num(j, dz_base_pdesc(i)->name, ca->base[i]);
    tb_json_obj(j, "se");
    for (int i = 0; i < TB_BASE_NPARAMS; i++) tb_json_num(j, dz_base_pdesc(i)->name, ca->base_se[i]);
    tb_json_end(j, '}');
    tb_json_end(j, '}');
}

static void json_candidate(tb_json *j, const tb_candidate *ca, const tb_candidate *b0)
{
    tb_json_obj(j, NULL);
    tb_json_str(j, "effect", tb_effect_name(ca->effect));
    tb_json_bool(j, "fitted", ca->fitted);
    tb_json_bool(j, "identifiable", ca->identifiable);
    tb_json_bool(j, "physical", ca->physical);
    if (ca->reason[0]) tb_json_str(j, "reason", ca->reason);
    if (ca->fitted) {
        json_params(j, "params", ca, false);
        json_params(j, "params_se", ca, true);
        tb_json_obj(j, "vif");
        for (int i = 0; i < ca->np; i++) tb_json_num(j, tb_effect_param_name(ca->effect, i), ca->vif[i]);
        tb_json_end(j, '}');
        json_base(j, "base", ca);
        tb_json_num(j, "rss", ca->rss_m2);
        tb_json_num(j, "rms_m", ca->rms_m);
        tb_json_num(j, "aicc", ca->aicc);
        tb_json_num(j, "bic", ca->bic);
        tb_json_num(j, "daicc", ca->aicc - b0->aicc);
        tb_json_num(j, "heldout_rms", ca->heldout_rms_m);
        tb_json_num(j, "refit_rms_m", ca->refit_rms_m);
        tb_json_num(j, "forecast_rms_m", ca->forecast_rms_m);
        tb_json_num(j, "reduction_pct", ca->reduction_pct);
        tb_json_num(j, "f_stat", ca->f_stat);
        tb_json_num(j, "p_value", ca->p_value);
        tb_json_num(j, "lr_p_value", ca->lr_p_value);
        tb_json_num(j, "rho1", ca->rho1);
        tb_json_num(j, "n_eff", ca->n_eff);
        tb_json_bool(j, "significant", ca->significant);
        tb_json_bool(j, "improves_heldout", ca->improves);
        tb_json_int(j, "iterations", ca->iterations);
        tb_json_bool(j, "converged", ca->converged);
        tb_json_num(j, "decrement", ca->decrement);
    }
    tb_json_end(j, '}');
}

// A model confidence set (`confidence_set`: formats.md).
static void json_conf(tb_json *j, const tb_conf_member *conf, int n)
{
    tb_json_arr(j, "confidence_set");
    for (int k = 0; k < n; k++) {
        const tb_conf_member *c = &conf[k];
        tb_json_obj(j, NULL);
        tb_json_str(j, "step", c->name);
        tb_json_str(j, "kind", c->kind);
        tb_json_num(j, "daicc", c->daicc);
        tb_json_num(j, "weight", c->weight);
        tb_json_num(j, "heldout_rms_m", c->heldout_rms_m);
        tb_json_num(j, "p_value", c->p_value);
        tb_json_bool(j, "taken", c->taken);
        tb_json_end(j, '}');
    }
    tb_json_end(j, ']');
}

static void json_verdicts(tb_json *j, const tb_discovery *d)
{
    tb_json_arr(j, "indistinguishable");
    for (int e = 1; e < TB_EFFECT_COUNT; e++)
        if (d->indist[e]) tb_json_str(j, NULL, tb_effect_name((tb_effect_id)e));
    for (int k = 0; k < d->n_indist_terms; k++) tb_json_str(j, NULL, d->indist_terms[k]);
    tb_json_end(j, ']');
    json_conf(j, d->conf, d->n_conf);
    tb_json_arr(j, "not_identifiable");
    for (int e = 1; e < TB_EFFECT_COUNT; e++)
        if (!d->cand[e].identifiable) {
            tb_json_obj(j, NULL);
            tb_json_str(j, "effect", tb_effect_name((tb_effect_id)e));
            tb_json_str(j, "reason", d->cand[e].reason);
            tb_json_end(j, '}');
        }
    tb_json_end(j, ']');
}

static void json_base_model(tb_json *j, const tb_discovery *d)
{
    const tb_candidate *b0 = &d->cand[0];
    tb_json_obj(j, "base_model");
    tb_json_str(j, "description", d->base_desc);
    json_base(j, "coefficients", b0);
    tb_json_num(j, "rss", b0->rss_m2);
    tb_json_num(j, "rms_m", b0->rms_m);
    tb_json_num(j, "aicc", b0->aicc);
    tb_json_num(j, "bic", b0->bic);
    tb_json_num(j, "heldout_rms", b0->heldout_rms_m);
    tb_json_num(j, "rho1", b0->rho1);
    tb_json_num(j, "n_eff", b0->n_eff);
    tb_json_int(j, "iterations", b0->iterations);
    tb_json_bool(j, "converged", b0->converged);
    tb_json_num(j, "decrement", b0->decrement);
    tb_json_end(j, '}');
}

static void json_data(tb_json *j, const tb_discovery *d)
{
    tb_json_obj(j, "data");
    tb_json_int(j, "trials", d->n_trials);
    tb_json_int(j, "train", d->n_train);
    tb_json_int(j, "heldout", d->n_heldout);
    tb_json_str(j, "holdout", d->holdout_desc);
    tb_json_int(j, "residuals", (long)d->n_obs);
    tb_json_num(j, "n_eff_common", d->n_eff_common);
    tb_json_num(j, "noise_m", d->noise_m);
    tb_json_int(j, "simulations", d->simulations);
    tb_json_obj(j, "residual_correlation");
    tb_json_num(j, "along_track_vs_surge", d->corr_along_u);
    tb_json_num(j, "cross_track_vs_yaw_rate", d->corr_cross_r);
    tb_json_end(j, '}');
    tb_json_num(j, "elapsed_s", d->elapsed_s);
    tb_json_end(j, '}');
}

static void json_step(tb_json *j, const tb_ext_step *s)
{
    tb_json_obj(j, NULL);
    bool term = s->kind == TB_STEP_TERM, law = s->kind == TB_STEP_LAW;
    tb_json_str(j, "kind", law ? "law" : term ? "term" : "effect");
    if (law) {
        tb_json_str(j, "coefficient", s->coefficient);
        tb_json_str(j, "factor", s->factor);
    } else if (term) {
        tb_json_str(j, "equation", s->equation);
        tb_json_str(j, "term", s->term);
    } else {
        tb_json_str(j, "effect", tb_effect_name(s->effect));
    }
    static const char *const keys[6] = {"params", "params_se", "params_at_step", "params_at_step_se",
                                        "params_se_given_body", "params_at_step_se_given_body"};
    const double *const vals[6] = {s->params, s->params_se, s->params_at_step, s->params_at_step_se,
                                   s->params_se_given_body, s->params_at_step_se_given_body};
    for (int q = 0; q < (s->se_with_body ? 6 : 4); q++) {
        const double *v = vals[q];
        tb_json_obj(j, keys[q]);
        for (int i = 0; i < s->np; i++) tb_json_num(j, law ? (i ? "c0" : "c1") : term ? "coef" : tb_effect_param_name(s->effect, i), v[i]);
        tb_json_end(j, '}');
    }
    tb_json_num(j, "p_value", s->p_value);
    tb_json_num(j, "heldout_rms_m", s->heldout_rms_m);
    tb_json_num(j, "refit_rms_m", s->refit_rms_m);
    tb_json_num(j, "forecast_rms_m", s->forecast_rms_m);
    tb_json_num(j, "reduction_pct", s->reduction_pct);
    tb_json_num(j, "stability", s->stability);
    tb_json_int(j, "iterations", s->iterations);
    tb_json_bool(j, "converged", s->converged);
    tb_json_num(j, "decrement", s->decrement);
    if (term || law) tb_json_str(j, "meaning", s->meaning);
    json_conf(j, s->conf, s->n_conf);
    tb_json_end(j, '}');
}

// The extended model, the stability of its steps and of the leading cause.
static void json_extension(tb_json *j, const tb_discovery *d)
{
    tb_json_arr(j, "extension");
    for (int k = 0; k < d->n_steps; k++) json_step(j, &d->steps[k]);
    tb_json_end(j, ']');
    tb_json_str(j, "extension_note", d->extension_note);
    tb_json_obj(j, "resampling");
    tb_json_str(j, "method", d->resampling);
    tb_json_int(j, "resamples", d->n_resamples);
    tb_json_str(j, "skipped", d->resamples_skipped);
    tb_json_end(j, '}');
    tb_json_bool(j, "leading_stable", d->leading_stable);
    tb_json_arr(j, "leading_by_subset");
    for (int k = 0; k < d->n_subsets; k++) {
        const tb_subset_answer *a = &d->leading_by_subset[k];
        tb_json_obj(j, NULL);
        tb_json_str(j, "subset", a->subset);
        tb_json_str(j, "effect", a->effect);
        if (a->skipped[0]) tb_json_str(j, "skipped", a->skipped);
        if (isfinite(a->reduction_pct)) tb_json_num(j, "reduction_pct", a->reduction_pct);
        if (a->whole.name[0]) json_probe(j, "whole_leader", &a->whole);
        tb_json_end(j, '}');
    }
    tb_json_end(j, ']');
    if (d->probe.name[0]) json_probe(j, "probe", &d->probe);
}

// A trial's measured start: the measurements at t_start, their SEs (the
// priors' sigmas) and the columns' per-sample scatter.
static void json_measured_start(tb_json *j, const tb_trial_residual *r)
{
    tb_json_obj(j, "measured_start");
    tb_json_bool(j, "prior", r->start_prior);
    const char *names[3] = {"u0", "v0", "r0"};
    for (int q = 0; q < 3; q++) {
        char key[32];
        tb_json_num(j, names[q], r->meas_uvr0[q]);
        snprintf(key, sizeof key, "%s_se", names[q]);
        tb_json_num(j, key, r->meas_uvr0_se[q]);
        snprintf(key, sizeof key, "%s_column_sd", names[q]);
        tb_json_num(j, key, r->meas_sd_uvr[q]);
    }
    if (r->meas_psi0_se_rad > 0) {
        tb_json_num(j, "psi0", r->meas_psi0_rad);
        tb_json_num(j, "psi0_se", r->meas_psi0_se_rad);
        tb_json_num(j, "psi_column_sd", r->meas_sd_psi_rad);
    }
    tb_json_end(j, '}');
}

static void json_trials(tb_json *j, const tb_manifest *man, const tb_discovery *d)
{
    tb_json_arr(j, "trials");
    for (int i = 0; i < d->n_trials; i++) {
        const tb_trial_residual *r = &d->trials[i];
        tb_json_obj(j, NULL);
        tb_json_str(j, "trial", man->trials[r->trial].id);
        tb_json_bool(j, "heldout", r->heldout);
        tb_json_num(j, "rms_base_m", r->rms_base_m);
        tb_json_num(j, "rms_best_m", r->rms_best_m);
        tb_json_num(j, "radius_meas_m", r->radius_meas_m);
        tb_json_num(j, "radius_model_m", r->radius_model_m);
        tb_json_num(j, "period_meas_s", r->period_meas_s);
        tb_json_num(j, "period_model_s", r->period_model_s);
        tb_json_num(j, "resid_drift_x_mps", r->resid_drift_x_mps);
        tb_json_num(j, "resid_drift_y_mps", r->resid_drift_y_mps);
        tb_json_num(j, "heading_rms_base_rad", r->heading_rms_base_rad);
        tb_json_num(j, "dist_meas_m", r->dist_meas_m);
        tb_json_num(j, "dist_model_m", r->dist_model_m);
        tb_json_num(j, "turn_meas_rad", r->turn_meas_rad);
        tb_json_num(j, "turn_model_rad", r->turn_model_rad);
        tb_json_num(j, "phase_deg", r->phase_deg);
        tb_json_num(j, "phase_se_deg", r->phase_se_deg);
        tb_json_bool(j, "phase_identifiable", r->phase_identifiable);
        if (r->phase_fitted) tb_json_num(j, "phase_alt_dchi2", r->phase_alt_dchi2);
        tb_json_str(j, "initial_state", r->start);
        tb_json_num(j, "u0", r->u0_mps);
        tb_json_num(j, "v0", r->v0_mps);
        tb_json_num(j, "r0", r->r0_radps);
        if (r->start[0] == 'm') json_measured_start(j, r);
        tb_json_int(j, "discounted_samples", r->discounted);
        tb_json_arr(j, "sim_from");
        for (int q = 0; q < 6; q++) tb_json_num(j, NULL, r->sim_from[q]);
        tb_json_end(j, ']');
        tb_json_num(j, "sim_from_t_s", r->sim_from_t_s);
        tb_json_end(j, '}');
    }
    tb_json_end(j, ']');
}

// Per-trial nuisances and the robust loss (what the fits discounted).
static void json_nuisances(tb_json *j, const tb_discovery *d)
{
    tb_json_obj(j, "nuisances");
    tb_json_str(j, "phase", d->nu_phase);
    tb_json_str(j, "initial_state", d->nu_start);
    tb_json_int(j, "fitted_per_trial_total", d->n_nuisances);
    if (d->n_start_priors > 0) {
        tb_json_str(j, "initial_state_prior", "measured (prior)");
        tb_json_int(j, "trials_with_prior", d->n_start_priors);
        tb_json_num(j, "prior_widening", d->prior_widening);
        tb_json_obj(j, "prior_sigma");
        tb_json_num(j, "u0", d->prior_sigma_uvr[0]);
        tb_json_num(j, "v0", d->prior_sigma_uvr[1]);
        tb_json_num(j, "r0", d->prior_sigma_uvr[2]);
        tb_json_end(j, '}');
        tb_json_obj(j, "column_sd");
        tb_json_num(j, "u", d->meas_sd_uvr[0]);
        tb_json_num(j, "v", d->meas_sd_uvr[1]);
        tb_json_num(j, "r", d->meas_sd_uvr[2]);
        tb_json_end(j, '}');
        tb_json_str(j, "prior_description",
                    "a file's measured u, v, r at t_start (over ground, per recorded second; a quadratic over the first "
                    "quarter tail beat, refitted without samples beyond 3 SD) are Gaussian priors on the fitted u0, v0, "
                    "r0 with the fit's SE as sigma (median over trials in prior_sigma), times prior_widening (the Birge "
                    "ratio, when the model missed them by more than 6 SEs on average); the columns' per-sample SD "
                    "comes from their own second differences (column_sd), never from a truth; one residual row "
                    "(value - measured) sigma_pos / sigma per nuisance, beside the positions but not in rss, n_obs or "
                    "the tests' RSS");
    }
    tb_json_str(j, "description",
                "per trial, never counted as effects: the tail-beat phase at t_start when the manifest gives none "
                "(multi-start over 8 phases, then fitted with the model); the initial body velocities u0, v0, r0 of a "
                "track recorded in motion, at its first sample (t_start, or later: sim_from_t_s) (measured, then "
                "fitted with the measurement as a prior; else estimated from its first tail beat, then fitted); "
                "counted in k for AICc, BIC and the F test");
    tb_json_end(j, '}');
    tb_json_obj(j, "robust");
    tb_json_str(j, "loss", "least squares after outlier rejection: samples farther than max(8 robust SD, 15 mm) from the "
                           "running median of their 11 neighbours are discounted, before any fit (the same for every "
                           "candidate and the held-out scores)");
    tb_json_int(j, "discounted_samples", d->robust_discounted);
    tb_json_int(j, "samples", d->robust_samples);
    tb_json_end(j, '}');
}

// gain.forecast (docs/formats.md "Forecast score"), and which score decided.
static void json_forecast(tb_json *j, const tb_discovery *d)
{
    const tb_forecast *f = &d->forecast;
    tb_json_obj(j, "forecast");
    tb_json_num(j, "from_s", f->from_s);
    tb_json_num(j, "rms_before", f->rms_before);
    tb_json_num(j, "rms_after", f->rms_after);
    tb_json_num(j, "edmd", f->edmd);
    tb_json_num(j, "kinematic", f->kinematic);
    tb_json_int(j, "trials", f->trials);
    tb_json_int(j, "simulations", f->simulations);
    tb_json_str(j, "decides", f->decides);
    tb_json_str(j, "metric", f->metric);
    tb_json_end(j, '}');
}

const char *tb_fit_kind_name(tb_fit_kind k)
{
    static const char *const NAMES[TB_FIT_KINDS] = {"base", "candidates", "steps", "screening", "heldout", "folds", "other"};
    return k >= 0 && k < TB_FIT_KINDS ? NAMES[k] : "other";
}

// The base coefficients pattern by pattern (docs/formats.md "Coefficients per pattern").
static void json_per_pattern(tb_json *j, const tb_per_pattern *pp)
{
    static const char *const NAMES[TB_BASE_NPARAMS] = {"cd", "kd", "cl_beta", "tail_depth"};
    tb_json_obj(j, "per_pattern");
    tb_json_bool(j, "done", pp->done);
    tb_json_str(j, "note", pp->note);
    tb_json_arr(j, "coefficients");
    for (int k = 0; k < pp->nb; k++) tb_json_str(j, NULL, NAMES[pp->coef[k]]);
    tb_json_end(j, ']');
    tb_json_obj(j, "campaign");
    for (int k = 0; k < pp->nb; k++) tb_json_num(j, NAMES[pp->coef[k]], pp->campaign[pp->coef[k]]);
    tb_json_end(j, '}');
    tb_json_obj(j, "varies");
    tb_json_bool(j, "bias", pp->varies[0]);
    tb_json_bool(j, "amp", pp->varies[1]);
    tb_json_bool(j, "freq", pp->varies[2]);
    tb_json_end(j, '}');
    tb_json_int(j, "simulations", pp->simulations);
    tb_json_arr(j, "patterns");
    for (int k = 0; k < pp->n; k++) {
        const tb_pattern_coefs *r = &pp->p[k];
        tb_json_obj(j, NULL);
        tb_json_num(j, "bias_deg", r->bias_deg);
        tb_json_num(j, "amp_deg", r->amp_deg);
        tb_json_num(j, "freq_hz", r->freq_hz);
        tb_json_int(j, "trials", r->trials);
        tb_json_num(j, "rms_m", r->rms_m);
        tb_json_bool(j, "converged", r->converged);
        tb_json_bool(j, "failed", r->failed);
        for (int m = 0; m < pp->nb; m++) {
            const int i = pp->coef[m];
            tb_json_obj(j, NAMES[i]);
            tb_json_num(j, "value", r->value[i]);
            if (r->held[i]) tb_json_null(j, "se");
            else tb_json_num(j, "se", r->se[i]);
            tb_json_bool(j, "held", r->held[i]);
            tb_json_end(j, '}');
        }
        tb_json_end(j, '}');
    }
    tb_json_end(j, ']');
    tb_json_end(j, '}');
}

void tb_discovery_write_json(FILE *f, const tb_manifest *man, const tb_discovery *d)
{
    tb_json j;
    tb_json_init(&j, f, true);
    tb_json_obj(&j, NULL);
    const tb_candidate *named = &d->cand[d->effect], *b0 = &d->cand[0];
    tb_json_str(&j, "effect", tb_effect_name(d->effect));
    json_params(&j, "params", named, false);
    json_params(&j, "params_se", named, true);
    tb_json_obj(&j, "gain");
    tb_json_num(&j, "heldout_rms_before", b0->heldout_rms_m);
    tb_json_num(&j, "heldout_rms_after", named->heldout_rms_m);
    tb_json_num(&j, "reduction_pct", d->effect ? named->reduction_pct : 0.0);
    tb_json_str(&j, "metric", d->metric);
    json_forecast(&j, d);
    tb_json_end(&j, '}');
    tb_json_arr(&j, "candidates");
    for (int e = 1; e < TB_EFFECT_COUNT; e++) json_candidate(&j, &d->cand[e], b0);
    tb_json_end(&j, ']');
    json_extension(&j, d);
    if (d->failed_stage[0]) { // a stage after the answer failed: what it would have added is missing
        tb_json_obj(&j, "incomplete");
        tb_json_str(&j, "stage", d->failed_stage);
        tb_json_str(&j, "error", d->failed_error);
        tb_json_end(&j, '}');
    } else tb_json_null(&j, "incomplete");
    tb_json_str(&j, "residual_signature", d->signature);
    tb_json_obj(&j, "convergence");
    tb_json_int(&j, "fits", d->fits);
    tb_json_int(&j, "converged", d->fits_converged);
    tb_json_int(&j, "at_cap", d->fits_at_cap);
    tb_json_int(&j, "on_bound", d->fits_on_bound);
    tb_json_num(&j, "fraction", d->fits > 0 ? (double)d->fits_converged / d->fits : 1.0);
    tb_json_obj(&j, "by_kind");
    for (int k = 0; k < TB_FIT_KINDS; k++) {
        tb_json_obj(&j, tb_fit_kind_name((tb_fit_kind)k));
        tb_json_int(&j, "fits", d->fits_by_kind[k][0]);
        tb_json_int(&j, "converged", d->fits_by_kind[k][1]);
        tb_json_int(&j, "at_cap", d->fits_by_kind[k][2]);
        tb_json_end(&j, '}');
    }
    tb_json_end(&j, '}');
    tb_json_end(&j, '}');
    json_verdicts(&j, d);
    json_base_model(&j, d);
    dz_yardstick_json(&j, &d->yardstick);
    dz_identifiability_json(&j, &d->ident);
    if (d->per_pattern.n > 0 || d->per_pattern.note[0]) json_per_pattern(&j, &d->per_pattern);
    json_data(&j, d);
    json_nuisances(&j, d);
    json_trials(&j, man, d);
    if (d->design) dz_design_json(&j, "design", d->design); // discover --design N
    tb_json_end(&j, '}');
    tb_json_finish(&j);
}

tb_status tb_discovery_write_table(const char *path, const tb_manifest *man, const tb_discovery *d)
{
    tb_outfile of;
    tb_status st = tb_out_open(&of, path);
    if (st) return st;
    FILE *f = of.f;
    fprintf(f, "# discovery residual table: base model = %s; best = %s\n", d->base_desc, tb_effect_name(d->effect));
    fprintf(f, "trial,group,bias_deg,amp_deg,freq_hz,heldout,n,duration_s,rms_base_mm,rms_best_mm,heading_rms_base_deg,"
               "radius_meas_m,radius_model_m,period_meas_s,period_model_s,drift_meas_x_mps,drift_meas_y_mps,"
               "drift_model_x_mps,drift_model_y_mps,resid_drift_x_mps,resid_drift_y_mps,dist_meas_m,dist_model_m,"
               "turn_meas_deg,turn_model_deg,phase_deg,phase_se_deg,phase_identifiable,initial_state,u0_mps,v0_mps,r0_radps,"
               "discounted,u0_meas_mps,u0_meas_se_mps,v0_meas_mps,v0_meas_se_mps,r0_meas_radps,r0_meas_se_radps,from_x_m,from_y_m,from_psi_rad,from_u_mps,from_v_mps,from_r_radps,from_t_s\n");
    for (int i = 0; i < d->n_trials; i++) {
        const tb_trial_residual *r = &d->trials[i];
        const tb_trial *t = &man->trials[r->trial];
        fprintf(f, "%s,%s,%g,%g,%g,%d,%zu,%.4g,%.4g,%.4g,%.4g,%.5g,%.5g,%.5g,%.5g,%.4g,%.4g,%.4g,%.4g,%.4g,%.4g,%.5g,%.5g,%.5g,%.5g,",
                t->id, t->group, t->bias_deg, t->amp_deg, t->freq_hz, r->heldout, r->n, r->duration_s, 1e3 * r->rms_base_m,
                1e3 * r->rms_best_m, r->heading_rms_base_rad * 180 / M_PI, r->radius_meas_m, r->radius_model_m,
                r->period_meas_s, r->period_model_s, r->drift_meas_x_mps, r->drift_meas_y_mps, r->drift_model_x_mps,
                r->drift_model_y_mps, r->resid_drift_x_mps, r->resid_drift_y_mps, r->dist_meas_m, r->dist_model_m,
                r->turn_meas_rad * 180 / M_PI, r->turn_model_rad * 180 / M_PI);
        fprintf(f, "%.5g,%.3g,%d,%s,%.5g,%.5g,%.5g,%d", r->phase_deg, r->phase_se_deg, r->phase_identifiable, r->start,
                r->u0_mps, r->v0_mps, r->r0_radps, r->discounted);
        for (int q = 0; q < 3; q++) // the measured start (priors' centres and sigmas), empty for other starts
            if (r->start[0] == 'm') fprintf(f, ",%.5g,%.3g", r->meas_uvr0[q], r->meas_uvr0_se[q]);
            else fprintf(f, ",,");
        for (int q = 0; q < 6; q++) fprintf(f, ",%.10g", r->sim_from[q]);
        fprintf(f, ",%.10g\n", r->sim_from_t_s);
    }
    return tb_out_commit(&of);
}
