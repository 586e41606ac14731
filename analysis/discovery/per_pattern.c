// The base coefficients pattern by pattern (per_pattern.h).
#include "per_pattern.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "effects.h"
#include "laws.h"

// Same pattern: bias and amplitude within 0.01 deg, frequency within 1 mHz.
static bool same_pattern(const tb_pattern *a, const tb_pattern *b)
{
    const double deg = M_PI / 180;
    return fabs(a->bias_rad - b->bias_rad) < 0.01 * deg && fabs(a->amp_rad - b->amp_rad) < 0.01 * deg &&
           fabs(a->freq_hz - b->freq_hz) < 1e-3;
}

// The patterns in order of first appearance: pat_of[i] for every trial; returns their number.
static int number_patterns(const dz_campaign *c, int *pat_of, int *first)
{
    int n = 0;
    for (int i = 0; i < c->n; i++) {
        pat_of[i] = -1;
        for (int k = 0; k < n && pat_of[i] < 0; k++)
            if (same_pattern(&c->tr[first[k]].pat, &c->tr[i].pat)) pat_of[i] = k;
        if (pat_of[i] < 0) {
            first[n] = i;
            pat_of[i] = n++;
        }
    }
    return n;
}

static double *coef_slot(dz_params *q, int i) { return i == 0 ? &q->cd : i == 1 ? &q->kd : i == 2 ? &q->cl : &q->tail_d; }
static double coef_of(const dz_params *q, int i) { return i == 0 ? q->cd : i == 1 ? q->kd : i == 2 ? q->cl : q->tail_d; }

// One pattern: the coefficients of fit[] not held fitted, the undetermined
// held and the rest refitted, as many rounds as there are coefficients.
static tb_status fit_pattern(dz_campaign *c, const bool *fit, const dz_params *p, const int *idx, int nidx, int max_iter,
                             double vif_max, tb_pattern_coefs *row)
{
    dz_params q = *p;
    // The laws folded into this pattern's coefficients: its own values, then no law.
    dz_law_apply(p, &c->tr[idx[0]].pat, &q.cd, &q.kd, &q.cl, &q.tail_d);
    memset(q.law, 0, sizeof q.law);
    for (int i = 0; i < TB_BASE_NPARAMS; i++) {
        row->value[i] = *coef_slot(&q, i);
        row->se[i] = NAN;
        row->held[i] = !fit[i];
    }
    const dz_params start = q;
    tb_status st = TB_OK;
    for (int round = 0; round < TB_BASE_NPARAMS && st == TB_OK; round++) {
        dz_pdesc d[DZ_MAXP];
        int which[TB_BASE_NPARAMS], np = 0;
        for (int i = 0; i < TB_BASE_NPARAMS; i++)
            if (!row->held[i]) {
                d[np] = *dz_base_pdesc(i);
                which[np++] = i;
            }
        if (np == 0) break;
        dz_params f = start;
        dz_fit_result fr;
        if ((st = dz_fit(c, idx, nidx, &f, np, d, max_iter, &fr))) break;
        row->rms_m = fr.nobs ? sqrt(fr.rss / (double)fr.nobs) : NAN;
        row->converged = fr.converged;
        bool more = false;
        for (int k = 0; k < np; k++) {
            const int i = which[k];
            const double v = fr.value[k], se = fr.se[k];
            bool undetermined = !isfinite(v) || !isfinite(se) || !(fabs(se) < 0.5 * fabs(v)) ||
                                dz_param_confounded(v, se, fr.vif[k], 0, vif_max);
            row->value[i] = v;
            row->se[i] = se;
            if (undetermined) {
                row->held[i] = more = true;
                row->value[i] = coef_of(&start, i);
                row->se[i] = NAN;
            }
        }
        if (!more) break;
        // (The nuisances restart from the campaign's for the refit: the arrays
        // are the caller's copies, which this fit has moved.)
    }
    return st;
}

tb_status dz_per_pattern(dz_campaign *c, const bool *fit, const dz_params *p, const tb_discover_opts *o, dz_progress *pg,
                         tb_per_pattern *out)
{
    memset(out, 0, sizeof *out);
    for (int i = 0; i < TB_BASE_NPARAMS; i++)
        if (fit[i]) out->coef[out->nb++] = i;
    const double c0[TB_BASE_NPARAMS] = {p->cd, p->kd, p->cl, p->tail_d};
    memcpy(out->campaign, c0, sizeof c0);
    if (out->nb == 0) {
        snprintf(out->note, sizeof out->note, "the base coefficients are not fitted (--no-fit-base or nothing determined)");
        return TB_OK;
    }
    int *pat_of = malloc((size_t)c->n * sizeof *pat_of), *first = malloc((size_t)c->n * sizeof *first);
    int *idx = malloc((size_t)c->n * sizeof *idx);
    dz_nuis *nu = p->nu ? malloc(2 * (size_t)c->n * sizeof *nu) : NULL;
    tb_status st = pat_of && first && idx && (nu || !p->nu) ? TB_OK : tb_fail(TB_ERR_NOMEM, "discover: out of memory");
    const int np = st ? 0 : number_patterns(c, pat_of, first);
    if (st == TB_OK && !(out->p = calloc((size_t)np, sizeof *out->p))) st = tb_fail(TB_ERR_NOMEM, "discover: out of memory");
    // These fits are a diagnostic: they count neither as the answer's fits nor in its simulations.
    dz_convergence *conv = c->conv;
    const long nsim0 = c->nsim;
    const double prior_scale = c->prior_scale;
    c->conv = NULL;
    dz_progress_expect(pg, np);
    int nfailed = 0;
    char first_err[160] = "";
    for (int k = 0; k < np && st == TB_OK; k++) {
        int nidx = 0;
        for (int i = 0; i < c->n; i++)
            if (pat_of[i] == k) idx[nidx++] = i;
        dz_params q = *p;
        if (nu) { // the pattern's own copy of the nuisances, from the model's
            memcpy(nu, p->nu, (size_t)c->n * sizeof *nu);
            if (p->nu_se) memcpy(nu + c->n, p->nu_se, (size_t)c->n * sizeof *nu);
            else memset(nu + c->n, 0, (size_t)c->n * sizeof *nu);
            q.nu = nu;
            q.nu_se = nu + c->n;
        }
        tb_pattern_coefs *row = &out->p[out->n++];
        const tb_pattern *pat = &c->tr[first[k]].pat;
        row->bias_deg = pat->bias_rad * 180 / M_PI;
        row->amp_deg = pat->amp_rad * 180 / M_PI;
        row->freq_hz = pat->freq_hz;
        row->trials = nidx;
        char what[96];
        snprintf(what, sizeof what, "pattern %d of %d", k + 1, np);
        dz_progress_fit(pg, "per pattern", what);
        st = fit_pattern(c, fit, &q, idx, nidx, o->max_iter / 2 + 2, o->vif_max, row);
        if (st && st != TB_ERR_NOMEM) { // this pattern's row is missing; the others are still fitted
            row->failed = true;
            row->converged = false;
            row->rms_m = NAN;
            for (int i = 0; i < TB_BASE_NPARAMS; i++) row->value[i] = row->se[i] = NAN;
            if (nfailed++ == 0) snprintf(first_err, sizeof first_err, "%s", tb_last_error());
            if (o->verbose) fprintf(stderr, "discover: per pattern: %s failed: %s\n", what, tb_last_error());
            st = TB_OK;
            continue;
        }
        if (st == TB_OK && o->verbose) {
            fprintf(stderr, "discover: per pattern: bias %.3g amp %.3g freq %.3g (%d trials):", row->bias_deg, row->amp_deg,
                    row->freq_hz, nidx);
            for (int m = 0; m < out->nb; m++) {
                const int i = out->coef[m];
                fprintf(stderr, " %s %.4g%s", dz_law_coef_name(i), row->value[i], row->held[i] ? " (held)" : "");
            }
            fprintf(stderr, "\n");
        }
    }
    for (int k = 0; k < out->n; k++) {
        const tb_pattern_coefs *a = &out->p[k], *b = &out->p[0];
        out->varies[0] |= fabs(a->bias_deg - b->bias_deg) > 0.01;
        out->varies[1] |= fabs(a->amp_deg - b->amp_deg) > 0.01;
        out->varies[2] |= fabs(a->freq_hz - b->freq_hz) > 1e-3;
    }
    out->simulations = c->nsim - nsim0;
    c->nsim = nsim0;
    c->conv = conv;
    c->prior_scale = prior_scale;
    out->done = st == TB_OK;
    if (nfailed == 0)
        snprintf(out->note, sizeof out->note, "%d patterns; each fitted on its own trials with the model's effects held", out->n);
    else
        snprintf(out->note, sizeof out->note, "%d patterns; each fitted on its own trials with the model's effects held; "
                 "%d failed (first: %s)", out->n, nfailed, first_err);
    free(pat_of);
    free(first);
    free(idx);
    free(nu);
    return st;
}
