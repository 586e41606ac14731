// Per-trial nuisances of discovery (tail-beat phase, initial body
// velocities): one store per candidate, the base fit's phase multi-start,
// and the nuisances as the report gives them.
#include "nuisance.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "trials.h"

// --- nuisances --------------------------------------------------------------------
//
// Each candidate keeps its own per-trial nuisances (values and SEs), since
// the phase and initial velocities that fit best depend on the model.

dz_nuis *dz_nu_block(const dz_nuis_store *s, int e) { return s->nu ? s->nu + (size_t)e * (size_t)s->n : NULL; }
dz_nuis *dz_se_block(const dz_nuis_store *s, int e) { return s->se ? s->se + (size_t)e * (size_t)s->n : NULL; }

// Points p at block e, filled with a copy of `from`'s values.
void dz_nu_attach(const dz_nuis_store *s, int e, const dz_params *from, dz_params *p)
{
    p->nu = dz_nu_block(s, e);
    p->nu_se = dz_se_block(s, e);
    if (p->nu && from->nu && from->nu != p->nu) {
        memcpy(p->nu, from->nu, (size_t)s->n * sizeof *p->nu);
        memcpy(p->nu_se, from->nu_se, (size_t)s->n * sizeof *p->nu_se);
    }
}

// Allocated only when some trial fits a nuisance; the starting values are the
// manifest's phase and the measured, estimated or rest initial velocities.
tb_status dz_nu_init(dz_nuis_store *s, const dz_campaign *c)
{
    memset(s, 0, sizeof *s);
    s->n = c->n;
    unsigned any = 0;
    for (int i = 0; i < c->n; i++) any |= c->tr[i].fit_nu;
    if (!any) return TB_OK;
    size_t nb = (size_t)(DZ_NU_BLOCKS) * (size_t)c->n;
    s->nu = calloc(nb, sizeof *s->nu);
    s->se = calloc(nb, sizeof *s->se);
    if (!s->nu || !s->se) return tb_fail(TB_ERR_NOMEM, "discover: out of memory");
    for (int i = 0; i < c->n; i++) {
        s->nu[i].v[DZ_NU_PHASE] = c->tr[i].pat.phase_rad;
        for (int d = 0; d < 3; d++) s->nu[i].v[DZ_NU_U + d] = c->tr[i].uvr0[d];
    }
    return TB_OK;
}

void dz_nu_free(dz_nuis_store *s)
{
    free(s->nu);
    free(s->se);
    memset(s, 0, sizeof *s);
}

// Whether every trial of idx fits its phase (then a constant phase lag of
// the tail is the same as a shift of every phase, and cannot be fitted).
bool dz_phases_all_free(const dz_campaign *c, const int *idx, int nidx)
{
    for (int i = 0; i < nidx; i++)
        if (!(c->tr[idx[i]].fit_nu & 1u << DZ_NU_PHASE)) return false;
    return nidx > 0;
}

// The base fit. With nuisances: the phase multi-start on every trial (the
// held-out ones too, for their scores), the fit, then the multi-start again
// under the fitted coefficients, with each trial's best three starts refined
// (a poor start can pick the wrong phase of a weak weave), and a refit.
// Under the robot's own coefficients the first scan is not refined: nuisances
// fitted to a model that far off lead the base fit astray.
int dz_fit_base(dz_campaign *c, const int *train, int ntrain, dz_params *base, int np, const dz_pdesc *d, int max_iter,
                    dz_fit_result *fr)
{
    if (!base->nu) return dz_fit(c, train, ntrain, base, np, d, max_iter, fr);
    int *all = malloc((size_t)c->n * sizeof *all);
    if (!all) return tb_fail(TB_ERR_NOMEM, "discover: out of memory");
    for (int i = 0; i < c->n; i++) all[i] = i;
    int st = dz_scan_phases(c, all, c->n, base, DZ_PHASE_STARTS, 0);
    if (st == TB_OK) st = dz_fit(c, train, ntrain, base, np, d, max_iter, fr);
    if (st == TB_OK) st = dz_scan_phases(c, all, c->n, base, DZ_PHASE_STARTS, DZ_PHASE_REFINE);
    if (st == TB_OK) st = dz_fit(c, train, ntrain, base, np, d, max_iter, fr);
    free(all);
    return st;
}

// On the 72 real trials (an unknown robot, its identification) the paper's
// start ended at RSS 0.876 m^2 and the other at 0.092 (the data x
// (1 +- 1e-9): 0.875 and 0.093).
const double DZ_LIFT_FACTOR[DZ_LIFT_STARTS] = {1.0, 0.125};

int dz_fit_lift_starts(dz_campaign *c, const int *idx, int nidx, dz_params *q, int np, const dz_pdesc *d, int max_iter,
                       dz_start_fit fit, dz_fit_result *fr, double *start_rss, int *taken)
{
    const dz_params q0 = *q;
    const size_t nb = (size_t)c->n * sizeof(dz_nuis);
    dz_nuis *nu0 = q0.nu ? malloc(nb) : NULL, *best_nu = q0.nu ? malloc(nb) : NULL;
    if (q0.nu && (!nu0 || !best_nu)) {
        free(nu0);
        free(best_nu);
        return tb_fail(TB_ERR_NOMEM, "discover: out of memory");
    }
    if (nu0) memcpy(nu0, q0.nu, nb);
    dz_params best = q0;
    dz_fit_result fs;
    int st = TB_OK, kbest = -1;
    for (int k = 0; k < DZ_LIFT_STARTS && st == TB_OK; k++) {
        dz_params s = q0;
        s.cl = q0.cl * DZ_LIFT_FACTOR[k];
        if (nu0) memcpy(s.nu, nu0, nb);
        if ((st = fit(c, idx, nidx, &s, np, d, max_iter, &fs))) break;
        start_rss[k] = fs.rss;
        if (kbest < 0 || fs.rss < fr->rss) {
            kbest = k;
            *fr = fs;
            best = s;
            if (best_nu) memcpy(best_nu, s.nu, nb);
        }
    }
    *taken = kbest;
    if (st == TB_OK) {
        *q = best;
        if (best_nu) memcpy(q->nu, best_nu, nb);
    }
    free(nu0);
    free(best_nu);
    return st;
}

// Median over the trials with a measured start of one of their figures.
static double median_measured(const dz_campaign *c, size_t off, int q)
{
    double *v = malloc((size_t)(c->n > 0 ? c->n : 1) * sizeof *v);
    int m = 0;
    for (int i = 0; v && i < c->n; i++)
        if (c->tr[i].start == 'm') v[m++] = ((const double *)((const char *)&c->tr[i] + off))[q];
    double med = m ? dz_median(v, m) : 0;
    free(v);
    return med;
}

// Where the nuisances come from, for the report.
void dz_describe_nuisances(const dz_campaign *c, tb_discovery *out)
{
    int nph = 0, ns[3] = {0};
    for (int i = 0; i < c->n; i++) {
        nph += (c->tr[i].fit_nu >> DZ_NU_PHASE) & 1u;
        ns[c->tr[i].start == 'm' ? 1 : c->tr[i].start == 'e' ? 2 : 0]++;
        out->robust_discounted += c->tr[i].discounted;
        out->robust_samples += (long)c->tr[i].n + c->tr[i].discounted;
    }
    snprintf(out->nu_phase, sizeof out->nu_phase, "%s", nph == 0 ? "manifest" : nph == c->n ? "fitted" : "mixed");
    const char *names[3] = {"rest", "measured", "estimated"};
    int which = -1, kinds = 0;
    for (int k = 0; k < 3; k++)
        if (ns[k]) { which = k; kinds++; }
    snprintf(out->nu_start, sizeof out->nu_start, "%s", kinds == 1 ? names[which] : "mixed");
    for (int i = 0; i < c->n; i++) out->n_start_priors += c->tr[i].start == 'm' && (c->tr[i].fit_nu & 1u << DZ_NU_U);
    for (int q = 0; q < 3 && out->n_start_priors; q++) {
        out->prior_sigma_uvr[q] = median_measured(c, offsetof(dz_trial, meas0_se), q);
        out->meas_sd_uvr[q] = median_measured(c, offsetof(dz_trial, meas_sd), q);
    }
}

// Per-trial nuisances under the chosen model p, into the residual rows.
void dz_report_nuisances(const dz_campaign *c, const dz_params *p, tb_discovery *out)
{
    out->prior_widening = c->prior_scale > 1 ? c->prior_scale : 1;
    for (int k = 0; k < out->n_trials; k++) {
        tb_trial_residual *r = &out->trials[k];
        const dz_trial *t = &c->tr[r->trial];
        const dz_nuis *se = p->nu_se ? &p->nu_se[r->trial] : NULL;
        r->phase_fitted = (t->fit_nu >> DZ_NU_PHASE) & 1u;
        r->phase_deg = dz_trial_phase(c, p, r->trial) * 180 / M_PI; // the phase simulated
        r->phase_se_deg = r->phase_fitted && se ? se->v[DZ_NU_PHASE] * 180 / M_PI : 0;
        r->phase_alt_dchi2 = r->phase_fitted ? t->phase_alt_dchi2 : INFINITY;
        r->phase_identifiable = !r->phase_fitted || (r->phase_se_deg < 30 && !(r->phase_alt_dchi2 < 4));
        snprintf(r->start, sizeof r->start, "%s", t->start == 'm' ? "measured" : t->start == 'e' ? "estimated" :
                 t->rest_fitted ? "rest (velocities fitted)" : "rest");
        // The model's own initial state (a measured start's nuisances are over ground).
        tb_model m;
        double y0[TB_NSTATE_MAX];
        if (dz_trial_model(c, p, r->trial, &m, y0) == TB_OK) {
            r->u0_mps = y0[3];
            r->v0_mps = y0[4];
            r->r0_radps = y0[5];
        } else {
            r->u0_mps = r->v0_mps = r->r0_radps = NAN;
        }
        r->start_prior = t->start == 'm' && (t->fit_nu & 1u << DZ_NU_U);
        if (t->start == 'm') {
            memcpy(r->meas_uvr0, t->meas0, sizeof r->meas_uvr0);
            memcpy(r->meas_uvr0_se, t->meas0_se, sizeof r->meas_uvr0_se);
            memcpy(r->meas_sd_uvr, t->meas_sd, sizeof r->meas_sd_uvr);
            r->meas_psi0_rad = t->meas0[3];
            r->meas_psi0_se_rad = t->meas0_se[3];
            r->meas_sd_psi_rad = t->meas_sd[3];
        }
        r->discounted = t->discounted;
    }
}

