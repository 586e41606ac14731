// The forecast score: a trial's nuisances (phase, starting velocities) and
// pose fitted on its first part only, the rest predicted open-loop. Over a
// whole held-out trial, fitted starting velocities can stand in for an
// effect for the 5 s of a window; fitted on one tail beat, they cannot
// carry it over the rest. And a kinematic curve with as many free numbers
// per trial, fitted on the same first part, as the yardstick a model must
// beat to say it knows what it has not seen.
#include "forecast.h"

#include <gsl/gsl_multifit_nlinear.h>
#include <gsl/gsl_vector.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "parallel.h"
#include "tailbeat/sim.h"

#define FC_PENALTY 1.0 // m, residual of a failed simulation (as the evaluator's)

size_t dz_fc_first(const dz_trial *t, double from_s)
{
    size_t k = 0;
    while (k < t->n && t->t[k] - t->t[0] < from_s) k++;
    return k >= DZ_FC_MIN_FIRST && k < t->n ? k : 0;
}

int dz_fc_trial_free(const dz_trial *t, const dz_params *p)
{
    int k = 3;
    if (p->nu)
        for (int b = 0; b < DZ_NNU; b++) k += (t->fit_nu >> b) & 1u;
    return k;
}

// --- the physics' forecast ------------------------------------------------------------

typedef struct fc_pool {
    dz_campaign *c;
    const dz_params *p;
    const int *idx;
    const size_t *first;
    double *ss;
    int *st;
} fc_pool;

// Trial idx[k] simulated whole under p, aligned on its first samples, its
// squared error over the rest.
static void fc_one(void *ctx, int w, int k)
{
    (void)w;
    fc_pool *pl = ctx;
    const dz_campaign *c = pl->c;
    const int i = pl->idx[k];
    const dz_trial *t = &c->tr[i];
    const size_t n = t->n, k0 = pl->first[k];
    pl->ss[k] = 2.0 * (double)(n - k0) * FC_PENALTY * FC_PENALTY;
    pl->st[k] = TB_OK;
    tb_model m;
    double y0[TB_NSTATE_MAX], y1[TB_NSTATE_MAX];
    tb_status st = dz_trial_model(c, pl->p, i, &m, y0);
    double *ts = malloc(n * sizeof *ts), *ys = malloc(n * TB_NSTATE_MAX * sizeof *ys);
    tb_integrator *it = NULL;
    if (!ts || !ys) st = tb_fail(TB_ERR_NOMEM, "discover: out of memory for a forecast");
    const double scale = pl->p->fx.timebase_scale, cx = pl->p->fx.current_vx_mps, cy = pl->p->fx.current_vy_mps;
    if (st == TB_OK) st = dz_integrator(c, &m, &it);
    if (st == TB_OK) {
        for (size_t j = 0; j < n; j++) ts[j] = scale * t->t[j];
        st = tb_integrator_run(it, 0, y0, ts[n - 1], y1, (int)n, ts, ys);
    }
    tb_integrator_destroy(it);
    if (st == TB_OK) {
        const int ns = m.nstate;
        dz_trial head = *t;
        head.n = k0; // the pose from the first part alone
        double th, px, py;
        dz_rigid_align(&head, ts, cx, cy, ys, ys + 1, (size_t)ns, &th, &px, &py);
        const double ct = cos(th), sn = sin(th);
        double s = 0;
        for (size_t j = k0; j < n; j++) {
            double X = ys[j * ns], Y = ys[j * ns + 1];
            double ex = t->x[j] - (px + ct * X - sn * Y + cx * ts[j]);
            double ey = t->y[j] - (py + sn * X + ct * Y + cy * ts[j]);
            s += ex * ex + ey * ey;
        }
        pl->ss[k] = isfinite(s) ? s : pl->ss[k];
    } else if (st != TB_ERR_SOLVER) {
        pl->st[k] = st;
    }
    free(ts);
    free(ys);
}

int dz_forecast_ss(dz_campaign *c, const int *idx, int nidx, const dz_params *p, int max_iter, double *ss, size_t *n,
                   double *ss_trial, size_t *n_trial)
{
    *ss = 0;
    *n = 0;
    if (ss_trial)
        for (int k = 0; k < nidx; k++) ss_trial[k] = 0, n_trial[k] = 0;
    if (nidx == 0 || !(c->forecast_from_s > 0)) return TB_OK;
    // A campaign whose trials end at their first part: the fits see nothing after it.
    dz_campaign head = *c;
    head.tr = malloc((size_t)c->n * sizeof *head.tr);
    int *use = malloc((size_t)nidx * sizeof *use), *pos = malloc((size_t)nidx * sizeof *pos);
    size_t *first = malloc((size_t)nidx * sizeof *first);
    double *sk = malloc((size_t)nidx * sizeof *sk);
    int *stk = malloc((size_t)nidx * sizeof *stk);
    dz_nuis *nu = p->nu ? malloc((size_t)c->n * sizeof *nu) : NULL;
    tb_status st = head.tr && use && pos && first && sk && stk && (nu || !p->nu) ? TB_OK
                   : tb_fail(TB_ERR_NOMEM, "discover: out of memory for the forecast");
    int m = 0;
    if (st == TB_OK) {
        memcpy(head.tr, c->tr, (size_t)c->n * sizeof *head.tr);
        for (int k = 0; k < nidx; k++) {
            size_t k0 = dz_fc_first(&c->tr[idx[k]], c->forecast_from_s);
            if (!k0) continue;
            head.tr[idx[k]].n = k0;
            pos[m] = k;
            first[m] = k0;
            use[m++] = idx[k];
        }
    }
    dz_params q = *p;
    if (st == TB_OK && m > 0 && nu) {
        // From the trials' loaded starts, not from nuisances fitted on the whole trial.
        memcpy(nu, p->nu, (size_t)c->n * sizeof *nu);
        for (int k = 0; k < m; k++) {
            const dz_trial *t = &c->tr[use[k]];
            nu[use[k]].v[DZ_NU_PHASE] = t->pat.phase_rad;
            for (int d = 0; d < 3; d++) nu[use[k]].v[DZ_NU_U + d] = t->uvr0[d];
        }
        q.nu = nu;
        q.nu_se = NULL;
        bool phase = false;
        for (int k = 0; k < m; k++) phase |= (c->tr[use[k]].fit_nu >> DZ_NU_PHASE) & 1u;
        if (phase) st = dz_scan_phases(&head, use, m, &q, DZ_PHASE_STARTS, DZ_PHASE_REFINE);
        if (st == TB_OK && dz_count_nuis(&head, use, m, &q) > 0) {
            dz_fit_result fr;
            head.rss_only = true;
            st = dz_fit(&head, use, m, &q, 0, NULL, max_iter, &fr);
            // A fit that cannot simulate a trial leaves it as it was: scored as it stands.
            if (st == TB_ERR_SOLVER) st = TB_OK;
        }
    }
    if (st == TB_OK && m > 0) {
        fc_pool pl = {.c = c, .p = &q, .idx = use, .first = first, .ss = sk, .st = stk};
        tb_parallel_for(m, tb_parallel_threads(c->threads, m), fc_one, &pl);
        for (int k = 0; k < m && st == TB_OK; k++) {
            if (stk[k]) st = stk[k];
            *ss += sk[k];
            *n += c->tr[use[k]].n - first[k];
            if (ss_trial) {
                ss_trial[pos[k]] = sk[k];
                n_trial[pos[k]] = c->tr[use[k]].n - first[k];
            }
        }
    }
    c->nsim_forecast += head.nsim - c->nsim + m;
    free(head.tr);
    free(use);
    free(pos);
    free(first);
    free(sk);
    free(stk);
    free(nu);
    return st;
}

// --- the kinematic yardstick ----------------------------------------------------------

static void kin_state(const double *q, double tau, double *psi, double *s)
{
    *psi = q[2] + q[4] * tau + q[6] * tau * tau;
    *s = q[3] + q[5] * tau;
}

// Simpson's rule on each interval between samples (KIN_SUB sub-intervals).
#define KIN_SUB 8
void dz_kin_curve(const double *qin, int nfree, const double *t, size_t n, double *x, double *y)
{
    double q[DZ_KIN_MAXP] = {0};
    for (int i = 0; i < nfree && i < DZ_KIN_MAXP; i++) q[i] = qin[i];
    double X = q[0], Y = q[1];
    for (size_t k = 0; k < n; k++) {
        if (k > 0) {
            const double a = t[k - 1] - t[0], h = (t[k] - t[k - 1]) / KIN_SUB;
            double sx = 0, sy = 0;
            for (int j = 0; j <= KIN_SUB; j++) {
                double psi, s, wgt = (j == 0 || j == KIN_SUB) ? 1 : (j % 2 ? 4 : 2);
                kin_state(q, a + j * h, &psi, &s);
                sx += wgt * s * cos(psi);
                sy += wgt * s * sin(psi);
            }
            X += sx * h / 3;
            Y += sy * h / 3;
        }
        x[k] = X;
        y[k] = Y;
    }
}

typedef struct kin_data {
    const dz_trial *t;
    size_t k;
    int nfree;
    double *x, *y;
} kin_data;

static int kin_f(const gsl_vector *v, void *ctx, gsl_vector *f)
{
    kin_data *d = ctx;
    double q[DZ_KIN_MAXP];
    for (int i = 0; i < d->nfree; i++) q[i] = gsl_vector_get(v, (size_t)i);
    dz_kin_curve(q, d->nfree, d->t->t, d->k, d->x, d->y);
    for (size_t j = 0; j < d->k; j++) {
        gsl_vector_set(f, 2 * j, d->t->x[j] - d->x[j]);
        gsl_vector_set(f, 2 * j + 1, d->t->y[j] - d->y[j]);
    }
    return GSL_SUCCESS;
}

// One Levenberg-Marquardt fit from q (updated); its residual sum of squares.
static double kin_fit(kin_data *d, double *q)
{
    const size_t nr = 2 * d->k, np = (size_t)d->nfree;
    gsl_multifit_nlinear_parameters fp = gsl_multifit_nlinear_default_parameters();
    fp.trs = gsl_multifit_nlinear_trs_lm;
    gsl_multifit_nlinear_workspace *w = gsl_multifit_nlinear_alloc(gsl_multifit_nlinear_trust, &fp, nr, np);
    if (!w) return INFINITY;
    gsl_multifit_nlinear_fdf fdf = {.f = kin_f, .df = NULL, .fvv = NULL, .n = nr, .p = np, .params = d};
    gsl_vector_view x0 = gsl_vector_view_array(q, np);
    double ss = INFINITY;
    int info;
    if (gsl_multifit_nlinear_init(&x0.vector, &fdf, w) == GSL_SUCCESS) {
        gsl_multifit_nlinear_driver(200, 1e-12, 1e-12, 1e-12, NULL, NULL, &info, w);
        const gsl_vector *f = gsl_multifit_nlinear_residual(w);
        double s = 0;
        for (size_t i = 0; i < nr; i++) s += gsl_vector_get(f, i) * gsl_vector_get(f, i);
        if (isfinite(s)) {
            ss = s;
            for (size_t i = 0; i < np; i++) q[i] = gsl_vector_get(gsl_multifit_nlinear_position(w), i);
        }
    }
    gsl_multifit_nlinear_free(w);
    return ss;
}

int dz_kin_forecast_ss(const dz_trial *t, size_t k, int nfree, double *ss, double *qout)
{
    *ss = 0;
    if (nfree < 3) nfree = 3;
    if (nfree > DZ_KIN_MAXP) nfree = DZ_KIN_MAXP;
    if (k < 2 || k >= t->n) return tb_fail(TB_ERR_INPUT, "discover: a kinematic forecast needs a first part and a rest");
    double *x = malloc(t->n * sizeof *x), *y = malloc(t->n * sizeof *y);
    if (!x || !y) {
        free(x);
        free(y);
        return tb_fail(TB_ERR_NOMEM, "discover: out of memory");
    }
    kin_data d = {.t = t, .k = k, .nfree = nfree, .x = x, .y = y};
    // Starts: the chord of the first part gives heading and speed; the turn
    // rate from a few values (a turn over one beat is easily mistaken).
    const double dx = t->x[k - 1] - t->x[0], dy = t->y[k - 1] - t->y[0], dur = t->t[k - 1] - t->t[0];
    double best[DZ_KIN_MAXP] = {0}, best_ss = INFINITY;
    const double r_start[] = {0, -0.5, 0.5, -1.5, 1.5};
    for (int s = 0; s < (nfree > 4 ? 5 : 1); s++) {
        double q[DZ_KIN_MAXP] = {t->x[0], t->y[0], atan2(dy, dx), dur > 0 ? hypot(dx, dy) / dur : 0, r_start[s], 0, 0};
        q[2] -= 0.5 * r_start[s] * dur; // the chord's heading is the mean heading over the part
        double e = kin_fit(&d, q);
        if (e < best_ss) {
            best_ss = e;
            memcpy(best, q, sizeof best);
        }
    }
    for (int i = nfree; i < DZ_KIN_MAXP; i++) best[i] = 0;
    dz_kin_curve(best, nfree, t->t, t->n, x, y);
    double s = 0;
    for (size_t j = k; j < t->n; j++) {
        double ex = t->x[j] - x[j], ey = t->y[j] - y[j];
        s += ex * ex + ey * ey;
    }
    *ss = isfinite(s) ? s : 2.0 * (double)(t->n - k) * FC_PENALTY * FC_PENALTY;
    if (qout) memcpy(qout, best, sizeof best);
    free(x);
    free(y);
    return TB_OK;
}

// --- the campaign's figures -----------------------------------------------------------

static int cmp_dbl(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return x < y ? -1 : x > y;
}

void dz_fc_setup(dz_campaign *c, double from_s)
{
    c->forecast_from_s = 0;
    if (from_s > 0) {
        c->forecast_from_s = from_s;
        return;
    }
    // Two tail beats of the campaign's median frequency and at least 2 s: from positions
    // alone one beat sets a trial's starting velocities and phase so loosely
    // that the forecast is mostly that start carried forward, which favours
    // terms that damp the motion over the true one (slow_regime_hidden_term).
    // At most half of the median trial, so that half is forecast.
    double *f = malloc(2 * (size_t)c->n * sizeof *f), *dur = f ? f + c->n : NULL;
    int m = 0;
    for (int i = 0; f && i < c->n; i++) {
        dur[i] = c->tr[i].n > 1 ? c->tr[i].t[c->tr[i].n - 1] - c->tr[i].t[0] : 0;
        if (c->tr[i].pat.freq_hz > 0) f[m++] = c->tr[i].pat.freq_hz;
    }
    if (m > 0) {
        qsort(f, (size_t)m, sizeof *f, cmp_dbl);
        qsort(dur, (size_t)c->n, sizeof *dur, cmp_dbl);
        c->forecast_from_s = fmin(fmax(2 / f[m / 2], 2.0), 0.5 * dur[c->n / 2]);
    }
    free(f);
}

void dz_fc_summary(dz_campaign *c, const int *test, int ntest, bool all, const dz_params *p, tb_discovery *out)
{
    tb_forecast *f = &out->forecast;
    f->from_s = c->forecast_from_s;
    f->rms_before = out->cand[0].forecast_rms_m;
    f->rms_after = out->n_steps > 0 ? out->steps[out->n_steps - 1].forecast_rms_m : out->cand[out->effect].forecast_rms_m;
    f->edmd = out->yardstick.fitted ? out->yardstick.forecast_rms_m : NAN;
    f->simulations = c->nsim_forecast;
    double ss = 0;
    size_t n = 0;
    f->trials = 0;
    const int nt = all ? c->n : ntest;
    int moving = 0;
    for (int k = 0; k < nt && c->forecast_decides; k++) moving += c->tr[all ? k : test[k]].start != 'r';
    snprintf(f->decides, sizeof f->decides, "%s", !(f->from_s > 0) || moving == 0 ? "heldout" : moving == nt ? "forecast" : "mixed");
    for (int k = 0; k < nt && f->from_s > 0; k++) {
        const dz_trial *t = &c->tr[all ? k : test[k]];
        size_t k0 = dz_fc_first(t, f->from_s);
        double e;
        if (!k0 || dz_kin_forecast_ss(t, k0, dz_fc_trial_free(t, p), &e, NULL)) continue;
        ss += e;
        n += t->n - k0;
        f->trials++;
    }
    f->kinematic = n ? sqrt(ss / (double)n) : NAN;
    snprintf(f->metric, sizeof f->metric,
             "RMS 2-D position error of the held-out trials after their first %.3g s, each trial's nuisances and "
             "pose fitted on that first part only and the rest predicted without refit; kinematic: heading "
             "quadratic and speed linear in time, as many free numbers per trial as the physics",
             f->from_s);
}
