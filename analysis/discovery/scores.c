// Scores shared by the leading step and the extension: held-out errors with
// the trials' nuisances refitted, the nested F test, AICc, and the entries of
// the leading cause by subset.
#include "scores.h"

#include <gsl/gsl_cdf.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "forecast.h"
#include "tailbeat/effect.h"

// Sum of squared 2-D errors of p on the held-out trials `idx`. Their
// nuisances (phase, initial velocities) are fitted first with the model held
// fixed, as their pose is: they are properties of the trial, not the model
// (started from the base fit's multi-start, which covered every trial). A
// model that cannot simulate a held-out trial scores the failed simulation's
// penalty there: it predicts that trial badly, it does not stop discovery.
static int heldout_refit_ss(dz_campaign *c, const int *idx, int nidx, dz_params *p, int max_iter, double *ss, size_t *n)
{
    *ss = 0;
    *n = 0;
    if (nidx == 0) return TB_OK;
    int st0 = dz_score(c, idx, nidx, p, ss, n, NULL);
    if (st0 == TB_ERR_NOMEM) return st0;
    if (st0 || dz_count_nuis(c, idx, nidx, p) == 0) return TB_OK;
    // Kept only when they fit better than the starting ones and simulate.
    dz_nuis *keep = malloc((size_t)c->n * sizeof *keep);
    if (!keep) return tb_fail(TB_ERR_NOMEM, "discover: out of memory");
    memcpy(keep, p->nu, (size_t)c->n * sizeof *keep);
    double ss0 = *ss, ss1;
    size_t n1;
    dz_fit_result fr;
    const int kind = c->fit_kind;
    if (kind != TB_FIT_KIND_FOLD) c->fit_kind = TB_FIT_KIND_HELDOUT; // (a resample's are its fold's)
    int st = dz_fit(c, idx, nidx, p, 0, NULL, max_iter, &fr);
    c->fit_kind = kind;
    if (st == TB_OK && dz_score(c, idx, nidx, p, &ss1, &n1, NULL) == TB_OK && ss1 <= ss0) *ss = ss1;
    else memcpy(p->nu, keep, (size_t)c->n * sizeof *keep);
    free(keep);
    return st == TB_ERR_NOMEM ? st : TB_OK;
}

int dz_heldout_ss(dz_campaign *c, const int *idx, int nidx, dz_params *p, int max_iter, double *ss, size_t *n)
{
    return dz_heldout_score(c, idx, nidx, p, max_iter, ss, n, NULL);
}

double dz_fc_rms(double ss, size_t n)
{
    return n ? sqrt(ss / (double)n) : NAN;
}

// The whole-trial score first (it keeps the refitted nuisances in p->nu, as
// before), then, where it decides or is asked for, the forecast; trials in
// motion that it scored take their forecast in place of their whole-trial
// sum, the others are rescored under the refitted nuisances.
int dz_heldout_score(dz_campaign *c, const int *idx, int nidx, dz_params *p, int max_iter, double *ss, size_t *n,
                     dz_fc_acc *acc)
{
    int st = heldout_refit_ss(c, idx, nidx, p, max_iter, ss, n);
    if (st || nidx == 0) return st;
    int moving = 0;
    for (int k = 0; k < nidx && c->forecast_decides; k++) moving += c->tr[idx[k]].start != 'r';
    if (acc) {
        acc->ss_refit += *ss;
        acc->n_refit += *n;
    }
    if (!(c->forecast_from_s > 0) || (moving == 0 && !acc)) return TB_OK;
    double *sk = malloc((size_t)nidx * sizeof *sk);
    size_t *nk = malloc((size_t)nidx * sizeof *nk);
    int *rest = malloc((size_t)nidx * sizeof *rest);
    if (!sk || !nk || !rest) st = tb_fail(TB_ERR_NOMEM, "discover: out of memory");
    double fss = 0;
    size_t fn = 0;
    if (st == TB_OK) st = dz_forecast_ss(c, idx, nidx, p, max_iter, &fss, &fn, sk, nk);
    if (st == TB_OK && acc) {
        acc->ss_fc += fss;
        acc->n_fc += fn;
    }
    if (st == TB_OK && moving > 0) {
        double dss = 0, rss = 0;
        size_t dn = 0, rn = 0;
        int nrest = 0;
        for (int k = 0; k < nidx; k++) {
            if (c->tr[idx[k]].start != 'r' && nk[k] > 0) {
                dss += sk[k];
                dn += nk[k];
            } else {
                rest[nrest++] = idx[k];
            }
        }
        if (nrest == nidx) { // nothing in motion could be forecast: the whole-trial score
            dss = *ss;
            dn = *n;
        } else if (nrest > 0) {
            st = dz_score(c, rest, nrest, p, &rss, &rn, NULL);
            if (st == TB_ERR_SOLVER) st = TB_OK;
            dss += rss;
            dn += rn;
        }
        if (st == TB_OK) {
            *ss = dss;
            *n = dn;
        }
    }
    free(sk);
    free(nk);
    free(rest);
    return st;
}

bool dz_within_reach(double a, bool converged, double dec, double a_best, bool converged_best, double dec_best,
                     double margin)
{
    return a - a_best < margin + (converged ? 0 : dec) + (converged_best ? 0 : dec_best);
}

double dz_nested_p(double rss0, double rss1, double nobs, double n_eff1, int q, int np1, int ntrain, double *f_stat)
{
    double dof = nobs - np1 - 3.0 * ntrain;
    double dof2 = dof * n_eff1 / nobs;
    if (dof2 < 1) dof2 = 1;
    double drss = rss0 - rss1;
    double f = drss > 0 ? (drss / q) / (rss1 / dof) * (n_eff1 / nobs) : 0;
    if (f_stat) *f_stat = f;
    return gsl_cdf_fdist_Q(f, q, dof2);
}

double dz_aicc(double rss, double nobs, double n_eff, double k)
{
    return n_eff * log(rss / nobs) + 2 * k + (n_eff - k - 1 > 0 ? 2 * k * (k + 1) / (n_eff - k - 1) : INFINITY);
}

tb_subset_answer *dz_subset_answer_add(tb_discovery *out, const char *subset)
{
    if (out->n_subsets >= (int)(sizeof out->leading_by_subset / sizeof out->leading_by_subset[0])) return NULL;
    tb_subset_answer *a = &out->leading_by_subset[out->n_subsets++];
    memset(a, 0, sizeof *a);
    snprintf(a->subset, sizeof a->subset, "%s", subset);
    a->reduction_pct = NAN;
    return a;
}

const char *dz_step_name(const tb_discovery *out, int k)
{
    static _Thread_local char buf[80];
    if (k < 0 || k >= out->n_steps) return "none";
    const tb_ext_step *s = &out->steps[k];
    if (s->kind == TB_STEP_EFFECT) return tb_effect_name(s->effect);
    if (s->kind == TB_STEP_LAW) snprintf(buf, sizeof buf, "%s~%s", s->coefficient, s->factor);
    else snprintf(buf, sizeof buf, "%s:%s", s->equation, s->term);
    return buf;
}
