// Screening of the open library of terms (analysis/screen.h).
//
// Each trial's model track under p is w_k(p) (water frame) and, aligned as
// the evaluator does (trajfit.c), m_k = P + R(theta) w_k + c tau_k. About p,
// with one forward-sensitivity solve per trial,
//   meas_k - m_k(p + dp, P + dP, theta + dth)
//     ~ r_k - R(theta) dw_k/dp dp - R'(theta) w_k dth - dP,
// a linear least-squares problem in the base coefficients, the model's own
// terms, one library coefficient, the pose and the trial's fitted nuisances
// (phase, initial velocities; their columns are sensitivities of the same
// solve, from initial sensitivities and the models at nu +- h). The pose and
// the nuisances are eliminated trial by trial (projection on their columns:
// the nonlinear fits refit them, and without them a term that a phase or an
// initial velocity mimics ranked above the hidden one in short real-shaped
// trials), the shared coefficients over
// the campaign; a library term's RSS then follows from the Gram products
// alone: rss_j = rss_B - (z_j'r)^2 / z_j'z_j with z_j the term's column net
// of base and pose (one step of forward selection).
#include "screen.h"

#include <math.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "laws.h"
#include "parallel.h"
#include "tailbeat/sim.h"

dz_screen_opts dz_screen_opts_default(void)
{
    dz_screen_opts o = {.fit_cd = true, .fit_kd = true, .fit_cl = true, .fit_tail_depth = false};
    return o;
}

// --- one trial: sensitivity solve and Gram products net of the pose -----------

typedef struct screen_job {
    int trial;
    int st;
    double *G;     // ncol x ncol
    double *b;     // ncol
    double rr, rss0;
    int nloc;      // trial-local columns eliminated: the pose (3) and the fitted nuisances
    long steps;
    char msg[320];  // the worker thread's error message (messages are per thread)
} screen_job;

typedef struct screen_ctx {
    dz_campaign *c;
    const dz_params *p;
    const tb_sens_param *par;
    int ncol;
    screen_job *jobs;
    int njobs;
} screen_ctx;

// Inverse of the symmetric positive definite n x n matrix A (n <= NLOC_MAX)
// by Gauss-Jordan elimination with partial pivoting; non-zero when singular.
#define NLOC_MAX (3 + DZ_NNU)
static int inv_small(const double *A, int n, double *X)
{
    double a[NLOC_MAX][2 * NLOC_MAX];
    for (int i = 0; i < n; i++)
        for (int k = 0; k < 2 * n; k++) a[i][k] = k < n ? A[i * n + k] : (k - n == i);
    for (int c = 0; c < n; c++) {
        int piv = c;
        for (int i = c + 1; i < n; i++)
            if (fabs(a[i][c]) > fabs(a[piv][c])) piv = i;
        if (!(fabs(a[piv][c]) > 0) || !isfinite(a[piv][c])) return 1;
        if (piv != c)
            for (int k = 0; k < 2 * n; k++) { double t = a[c][k]; a[c][k] = a[piv][k]; a[piv][k] = t; }
        const double d = a[c][c];
        for (int k = 0; k < 2 * n; k++) a[c][k] /= d;
        for (int i = 0; i < n; i++) {
            if (i == c || a[i][c] == 0) continue;
            const double f = a[i][c];
            for (int k = 0; k < 2 * n; k++) a[i][k] -= f * a[c][k];
        }
    }
    for (int i = 0; i < n; i++)
        for (int k = 0; k < n; k++) X[i * n + k] = a[i][n + k];
    return 0;
}

// Columns A (2n x ncol, the model position's derivatives in the pool frame),
// the trial-local T (2n x nloc: the pose, then the nuisances' columns, which
// follow the ncol shared ones in dys) and the residual r; then the Gram
// products net of T.
static void gram(const dz_trial *t, const double *ts, const double *ys, const double *dys, int ns, int ncol, int nloc,
                 double th, double px, double py, double cx, double cy, double *A, screen_job *j)
{
    const double ct = cos(th), st = sin(th);
    const size_t n2 = 2 * t->n;
    const int nall = ncol + nloc - 3; // sensitivity columns per sample
    double *r = A + n2 * (size_t)ncol, *T = r + n2;
    double rss = 0;
    for (size_t k = 0; k < t->n; k++) {
        const double X = ys[k * ns], Y = ys[k * ns + 1];
        r[2 * k] = t->x[k] - (px + ct * X - st * Y + cx * ts[k]);
        r[2 * k + 1] = t->y[k] - (py + st * X + ct * Y + cy * ts[k]);
        rss += r[2 * k] * r[2 * k] + r[2 * k + 1] * r[2 * k + 1];
        const double *d = dys + k * (size_t)nall * ns;
        for (int c = 0; c < ncol; c++) {
            const double dX = d[c * ns], dY = d[c * ns + 1];
            A[(2 * k) * ncol + c] = ct * dX - st * dY;
            A[(2 * k + 1) * ncol + c] = st * dX + ct * dY;
        }
        double *tx = T + (2 * k) * (size_t)nloc, *ty = tx + nloc;
        tx[0] = -st * X - ct * Y; tx[1] = 1; tx[2] = 0;
        ty[0] = ct * X - st * Y;  ty[1] = 0; ty[2] = 1;
        for (int q = 3; q < nloc; q++) {
            const double dX = d[(ncol + q - 3) * ns], dY = d[(ncol + q - 3) * ns + 1];
            tx[q] = ct * dX - st * dY;
            ty[q] = st * dX + ct * dY;
        }
    }
    double TT[NLOC_MAX * NLOC_MAX] = {0}, Ti[NLOC_MAX * NLOC_MAX], Tr[NLOC_MAX] = {0};
    double *Ta = calloc((size_t)ncol * nloc, sizeof *Ta);
    if (!Ta) { j->st = tb_fail(TB_ERR_NOMEM, "screen: out of memory"); return; }
    memset(j->G, 0, (size_t)ncol * ncol * sizeof *j->G);
    memset(j->b, 0, (size_t)ncol * sizeof *j->b);
    double rr = 0;
    for (size_t i = 0; i < n2; i++) {
        const double *a = A + i * ncol, *ti = T + i * (size_t)nloc;
        for (int p = 0; p < nloc; p++) {
            for (int q = 0; q < nloc; q++) TT[p * nloc + q] += ti[p] * ti[q];
            Tr[p] += ti[p] * r[i];
            for (int c = 0; c < ncol; c++) Ta[c * nloc + p] += ti[p] * a[c];
        }
        for (int c = 0; c < ncol; c++) {
            j->b[c] += a[c] * r[i];
            double *g = j->G + (size_t)c * ncol;
            for (int e = 0; e <= c; e++) g[e] += a[c] * a[e];
        }
        rr += r[i] * r[i];
    }
    if (inv_small(TT, nloc, Ti)) {
        free(Ta);
        j->st = tb_fail(TB_ERR_INPUT, "screen: trial %d: the track does not fix the pose and the nuisances", t->index + 1);
        return;
    }
    // x'y - (T'x)' (T'T)^-1 (T'y) for every pair.
    double *W = malloc((size_t)ncol * nloc * sizeof *W), Wr[NLOC_MAX];
    if (!W) { free(Ta); j->st = tb_fail(TB_ERR_NOMEM, "screen: out of memory"); return; }
    for (int c = 0; c < ncol; c++)
        for (int p = 0; p < nloc; p++) {
            double v = 0;
            for (int q = 0; q < nloc; q++) v += Ti[p * nloc + q] * Ta[c * nloc + q];
            W[c * nloc + p] = v;
        }
    double rt = 0;
    for (int p = 0; p < nloc; p++) {
        Wr[p] = 0;
        for (int q = 0; q < nloc; q++) Wr[p] += Ti[p * nloc + q] * Tr[q];
        rt += Wr[p] * Tr[p];
    }
    for (int c = 0; c < ncol; c++) {
        const double *wc = W + c * nloc;
        double v = 0;
        for (int p = 0; p < nloc; p++) v += wc[p] * Tr[p];
        j->b[c] -= v;
        for (int e = 0; e <= c; e++) {
            double g = j->G[(size_t)c * ncol + e];
            for (int p = 0; p < nloc; p++) g -= wc[p] * Ta[e * nloc + p];
            j->G[(size_t)c * ncol + e] = j->G[(size_t)e * ncol + c] = g;
        }
    }
    j->rr = rr - rt;
    j->rss0 = rss;
    free(W);
    free(Ta);
}

// Step of the nuisances' central differences (phase rad, u0 and v0 m/s, r0 rad/s).
static const double NU_H[DZ_NNU] = {1e-6, 1e-7, 1e-8, 1e-7};

static void screen_one(screen_ctx *x, screen_job *j)
{
    const dz_campaign *c = x->c;
    const dz_trial *t = &c->tr[j->trial];
    tb_model m, mq[2 * DZ_NNU];
    double y0[TB_NSTATE_MAX];
    tb_status st = dz_trial_model(c, x->p, j->trial, &m, y0);
    const int ns = m.nstate, ncol = x->ncol;
    // The trial's fitted nuisances: each a TB_SENS_MODEL column after the
    // shared ones, from the models (and initial states) at nu +- h. They are
    // eliminated as free parameters: a measured start's prior row is left
    // out of the ranking (it would only shrink their columns' freedom).
    int kinds[DZ_NNU], nq = 0;
    for (int q = 0; q < DZ_NNU && x->p->nu; q++)
        if ((t->fit_nu >> q) & 1u) kinds[nq++] = q;
    const int nall = ncol + nq;
    const size_t n2 = 2 * t->n;
    tb_sens_param *par = malloc((size_t)nall * sizeof *par);
    double *yS0 = calloc((size_t)nall * ns, sizeof *yS0);
    dz_nuis *nub = nq ? malloc(2 * (size_t)c->n * sizeof *nub) : NULL;
    double *ts = malloc(t->n * sizeof *ts), *ys = malloc(t->n * (size_t)ns * sizeof *ys);
    double *dys = malloc(t->n * (size_t)ns * (size_t)nall * sizeof *dys);
    double *A = malloc((n2 * (size_t)ncol + n2 + (3 + DZ_NNU) * n2) * sizeof *A);
    tb_integrator *it = NULL;
    if (st == TB_OK && (!par || !yS0 || (nq && !nub) || !ts || !ys || !dys || !A))
        st = tb_fail(TB_ERR_NOMEM, "screen: out of memory for trial %d", t->index + 1);
    if (st == TB_OK) memcpy(par, x->par, (size_t)ncol * sizeof *par);
    for (int i = 0; i < nq && st == TB_OK; i++) {
        const int q = kinds[i];
        dz_params pp = *x->p, pm = *x->p;
        pp.nu = nub;
        pm.nu = nub + c->n;
        memcpy(pp.nu, x->p->nu, (size_t)c->n * sizeof *nub);
        memcpy(pm.nu, x->p->nu, (size_t)c->n * sizeof *nub);
        pp.nu[j->trial].v[q] += NU_H[q];
        pm.nu[j->trial].v[q] -= NU_H[q];
        double yp[TB_NSTATE_MAX], ym[TB_NSTATE_MAX];
        if ((st = dz_trial_model(c, &pp, j->trial, &mq[2 * i], yp)) || (st = dz_trial_model(c, &pm, j->trial, &mq[2 * i + 1], ym)))
            break;
        if (mq[2 * i].nstate != ns || mq[2 * i + 1].nstate != ns) {
            st = tb_fail(TB_ERR_SOLVER, "screen: a nuisance changes the model's states");
            break;
        }
        for (int k = 0; k < ns; k++) yS0[(size_t)(ncol + i) * ns + k] = (yp[k] - ym[k]) / (2 * NU_H[q]);
        par[ncol + i] = (tb_sens_param){.kind = TB_SENS_MODEL, .scale = 1, .model_plus = &mq[2 * i],
                                        .model_minus = &mq[2 * i + 1], .h = NU_H[q]};
    }
    const double scale = x->p->fx.timebase_scale;
    if (st == TB_OK) {
        for (size_t k = 0; k < t->n; k++) ts[k] = scale * t->t[k];
        st = dz_integrator(c, &m, &it);
    }
    // The steps the state needs are enough for a ranking (half the cost of
    // controlling the sensitivities' error too; the tests check the ranking).
    if (st == TB_OK) tb_integrator_set_sens_errcon(it, false);
    if (st == TB_OK) st = tb_integrator_run_sens0(it, 0, y0, yS0, (int)t->n, ts, ys, nall, par, dys);
    if (st == TB_OK) {
        double th, px, py;
        const double cx = x->p->fx.current_vx_mps, cy = x->p->fx.current_vy_mps;
        dz_rigid_align(t, ts, cx, cy, ys, ys + 1, (size_t)ns, &th, &px, &py);
        j->st = TB_OK;
        j->nloc = 3 + nq;
        gram(t, ts, ys, dys, ns, ncol, 3 + nq, th, px, py, cx, cy, A, j);
        st = j->st;
    }
    if (it) j->steps = tb_integrator_steps(it);
    tb_integrator_destroy(it);
    free(par);
    free(yS0);
    free(nub);
    free(ts);
    free(ys);
    free(dys);
    free(A);
    j->st = st;
    if (st) snprintf(j->msg, sizeof j->msg, "%s", tb_last_error());
}

static void screen_job_run(void *ctx, int w, int k)
{
    screen_ctx *x = ctx;
    screen_one(x, &x->jobs[k]);
}

// --- the linear fits ------------------------------------------------------------

// Cholesky factor of the nb x nb block B of G (scaled to a unit diagonal, with
// a tiny ridge so that a column the data do not see is held, not singular).
typedef struct base_fit {
    int nb;
    double *L, *s; // nb x nb factor, column scales
} base_fit;

static int base_factor(const double *G, int ncol, int nb, base_fit *f)
{
    f->nb = nb;
    f->L = calloc((size_t)(nb ? nb * nb : 1), sizeof *f->L);
    f->s = calloc((size_t)(nb ? nb : 1), sizeof *f->s);
    if (!f->L || !f->s) return 1;
    for (int i = 0; i < nb; i++) f->s[i] = G[(size_t)i * ncol + i] > 0 ? 1 / sqrt(G[(size_t)i * ncol + i]) : 0;
    for (int i = 0; i < nb; i++)
        for (int k = 0; k <= i; k++) {
            double v = G[(size_t)i * ncol + k] * f->s[i] * f->s[k] + (i == k ? 1e-10 : 0);
            for (int q = 0; q < k; q++) v -= f->L[i * nb + q] * f->L[k * nb + q];
            if (i == k) f->L[i * nb + i] = v > 0 ? sqrt(v) : 1e-5;
            else f->L[i * nb + k] = v / f->L[k * nb + k];
        }
    return 0;
}

// u' B^-1 v for vectors u, v over the base columns (u, v in G's units).
static double base_quad(const base_fit *f, const double *u, const double *v)
{
    double yu[64], yv[64], s = 0;
    for (int i = 0; i < f->nb; i++) {
        double a = u[i] * f->s[i], b = v[i] * f->s[i];
        for (int q = 0; q < i; q++) {
            a -= f->L[i * f->nb + q] * yu[q];
            b -= f->L[i * f->nb + q] * yv[q];
        }
        yu[i] = a / f->L[i * f->nb + i];
        yv[i] = b / f->L[i * f->nb + i];
        s += yu[i] * yv[i];
    }
    return s;
}

// B^-1 v over the base columns (v in G's units) into x: B = S^-1 L L' S^-1 in the factor's scaling.
static void base_solve(const base_fit *f, const double *v, double *x)
{
    double y[64];
    for (int i = 0; i < f->nb; i++) {
        double a = v[i] * f->s[i];
        for (int q = 0; q < i; q++) a -= f->L[i * f->nb + q] * y[q];
        y[i] = a / f->L[i * f->nb + i];
    }
    for (int i = f->nb - 1; i >= 0; i--) {
        double a = y[i];
        for (int q = i + 1; q < f->nb; q++) a -= f->L[q * f->nb + i] * x[q];
        x[i] = a / f->L[i * f->nb + i];
    }
    for (int i = 0; i < f->nb; i++) x[i] *= f->s[i];
}

static int cmp_rank(const void *a, const void *b)
{
    const dz_term_rank *x = a, *y = b;
    if (x->in_model != y->in_model) return x->in_model ? 1 : -1;
    if (x->rss_lin != y->rss_lin) return x->rss_lin < y->rss_lin ? -1 : 1;
    // Ties in an order of the terms themselves, not of the library's list.
    if (x->term.eq != y->term.eq) return x->term.eq < y->term.eq ? -1 : 1;
    int d = memcmp(x->term.pow, y->term.pow, sizeof x->term.pow);
    return d ? d : (int)x->term.absmask - (int)y->term.absmask;
}

// Ranks the library from the summed Gram products; columns: base [0, nb), library [nb, nb + nlib).
static int rank_terms(const double *G, const double *b, double rr, int ncol, int nb, const tb_term *lib, int nlib,
                      const bool *in_model, size_t nobs, int npose, bool sort, dz_term_rank *out, double *rss_base,
                      double *dbase)
{
    base_fit f = {0};
    double *gB = malloc((size_t)(nb ? nb : 1) * sizeof *gB), *gC = malloc((size_t)(nb ? nb : 1) * sizeof *gC);
    double *zz = malloc((size_t)nlib * sizeof *zz);
    int st = TB_OK;
    if (!gB || !gC || !zz || base_factor(G, ncol, nb, &f)) st = tb_fail(TB_ERR_NOMEM, "screen: out of memory");
    const double rssB = st ? 0 : rr - base_quad(&f, b, b);
    const double dof = (double)nobs - nb - npose - 1;
    int best = -1;
    for (int j = 0; j < nlib && st == TB_OK; j++) {
        const int cj = nb + j;
        for (int i = 0; i < nb; i++) gB[i] = G[(size_t)cj * ncol + i];
        zz[j] = G[(size_t)cj * ncol + cj] - base_quad(&f, gB, gB);
        const double zr = b[cj] - base_quad(&f, gB, b);
        dz_term_rank *o = &out[j];
        o->term = lib[j];
        o->in_model = in_model[j];
        o->corr_best = 0;
        if (in_model[j] || !(zz[j] > 1e-12 * G[(size_t)cj * ncol + cj]) || !(zz[j] > 0)) {
            o->coef_lin = 0;
            o->se_lin = INFINITY;
            o->rss_lin = rssB;
            o->gain_lin = 0;
        } else {
            o->coef_lin = zr / zz[j];
            o->gain_lin = zr * zr / zz[j];
            o->rss_lin = rssB - o->gain_lin;
            o->se_lin = sqrt(fmax(o->rss_lin, 0) / (dof > 1 ? dof : 1) / zz[j]);
            if (best < 0 || o->rss_lin < out[best].rss_lin) best = j;
        }
        o->term.coef = o->coef_lin;
        // The base columns' shift in the same fit, B^-1 (b_B - g_Bj coef) (dbase: nb per term).
        if (dbase && nb <= 64) {
            double v[64];
            for (int i = 0; i < nb; i++) v[i] = b[i] - gB[i] * o->coef_lin;
            base_solve(&f, v, dbase + (size_t)j * nb);
        }
    }
    for (int j = 0; j < nlib && st == TB_OK && best >= 0; j++) {
        const int cj = nb + j, cb = nb + best;
        for (int i = 0; i < nb; i++) {
            gB[i] = G[(size_t)cj * ncol + i];
            gC[i] = G[(size_t)cb * ncol + i];
        }
        double zb = G[(size_t)cj * ncol + cb] - base_quad(&f, gB, gC);
        out[j].corr_best = zz[j] > 0 && zz[best] > 0 ? fabs(zb) / sqrt(zz[j] * zz[best]) : 0;
    }
    if (st == TB_OK && sort) qsort(out, (size_t)nlib, sizeof *out, cmp_rank);
    *rss_base = rssB;
    free(f.L);
    free(f.s);
    free(gB);
    free(gC);
    free(zz);
    return st;
}

// --- entry points ----------------------------------------------------------------

// Sensitivity parameters: base coefficients, the model's own terms, the library.
static int sens_params(const dz_params *p, const dz_screen_opts *o, const tb_term *lib, int nlib, tb_sens_param *par,
                       bool *in_model)
{
    int n = 0;
    const struct { bool on; tb_sens_kind k; double v; } base[] = {
        {o->fit_cd, TB_SENS_CD, p->cd}, {o->fit_kd, TB_SENS_KD, p->kd},
        {o->fit_cl, TB_SENS_CL, p->cl}, {o->fit_tail_depth, TB_SENS_TAIL_DEPTH, p->tail_d},
    };
    for (int i = 0; i < 4; i++)
        if (base[i].on) par[n++] = (tb_sens_param){.kind = base[i].k, .scale = fabs(base[i].v) > 0 ? fabs(base[i].v) : 1};
    for (int k = 0; k < p->fx.nterms; k++) par[n++] = (tb_sens_param){.kind = TB_SENS_TERM, .term = p->fx.term[k], .scale = 1};
    for (int j = 0; j < nlib; j++) {
        in_model[j] = false;
        for (int k = 0; k < p->fx.nterms; k++) in_model[j] = in_model[j] || tb_term_same(&lib[j], &p->fx.term[k]);
        par[n + j] = (tb_sens_param){.kind = TB_SENS_TERM, .term = lib[j], .scale = 1};
    }
    return n;
}

int dz_screen_terms_ex(dz_campaign *c, const int *idx, int nidx, const dz_params *p, const tb_term *lib, int nlib,
                       const dz_screen_opts *opts, dz_term_rank *out, dz_screen_info *info)
{
    dz_screen_opts o = opts ? *opts : dz_screen_opts_default();
    if (nidx < 1 || nlib < 1) return tb_fail(TB_ERR_USAGE, "screen: %d trials and %d terms", nidx, nlib);
    const int nmax = 4 + TB_MAX_TERMS + nlib;
    tb_sens_param *par = malloc((size_t)nmax * sizeof *par);
    bool *in_model = malloc((size_t)nlib * sizeof *in_model);
    screen_job *jobs = calloc((size_t)nidx, sizeof *jobs);
    double *G = NULL, *b = NULL;
    int st = par && in_model && jobs ? TB_OK : tb_fail(TB_ERR_NOMEM, "screen: out of memory");
    int nb = st ? 0 : sens_params(p, &o, lib, nlib, par, in_model);
    const int ncol = nb + nlib;
    if (st == TB_OK) {
        G = calloc((size_t)ncol * ncol, sizeof *G);
        b = calloc((size_t)ncol, sizeof *b);
        for (int i = 0; i < nidx && G && b; i++) {
            jobs[i].trial = idx[i];
            jobs[i].G = malloc((size_t)ncol * ncol * sizeof *jobs[i].G);
            jobs[i].b = malloc((size_t)ncol * sizeof *jobs[i].b);
            if (!jobs[i].G || !jobs[i].b) st = tb_fail(TB_ERR_NOMEM, "screen: out of memory");
        }
        if (!G || !b) st = tb_fail(TB_ERR_NOMEM, "screen: out of memory");
    }
    dz_screen_info inf = {.nsens = ncol, .nsolves = nidx};
    if (st == TB_OK) {
        screen_ctx x = {.c = c, .p = p, .par = par, .ncol = ncol, .jobs = jobs, .njobs = nidx};
        tb_parallel_for(x.njobs, c->threads, screen_job_run, &x);
        double rr = 0;
        int nloc = 0; // trial-local parameters eliminated (pose and nuisances)
        for (int i = 0; i < nidx && st == TB_OK; i++) {
            // A trial the model cannot simulate about this point (CVODE
            // gives up) is left out of the linearisation; anything else stops it.
            if (jobs[i].st == TB_ERR_SOLVER) {
                inf.nsolves--;
                continue;
            }
            if (jobs[i].st) {
                st = tb_fail(jobs[i].st, "%s", jobs[i].msg);
                break;
            }
            for (size_t k = 0; k < (size_t)ncol * ncol; k++) G[k] += jobs[i].G[k];
            for (int k = 0; k < ncol; k++) b[k] += jobs[i].b[k];
            rr += jobs[i].rr;
            inf.rss0 += jobs[i].rss0;
            inf.steps += jobs[i].steps;
            inf.nobs += 2 * c->tr[idx[i]].n;
            nloc += jobs[i].nloc;
        }
        if (st == TB_OK && inf.nobs == 0)
            st = tb_fail(TB_ERR_SOLVER, "screen: the model could not be simulated on any of the %d trials", nidx);
        if (st == TB_OK) st = rank_terms(G, b, rr, ncol, nb, lib, nlib, in_model, inf.nobs, nloc, true, out, &inf.rss_base_lin, NULL);
    }
    if (info) *info = inf;
    for (int i = 0; i < nidx && jobs; i++) {
        free(jobs[i].G);
        free(jobs[i].b);
    }
    free(jobs);
    free(par);
    free(in_model);
    free(G);
    free(b);
    return st;
}

int dz_screen_terms(dz_campaign *c, const int *idx, int nidx, const dz_params *p, const tb_term *lib, int nlib,
                    dz_term_rank *out)
{
    return dz_screen_terms_ex(c, idx, nidx, p, lib, nlib, NULL, out, NULL);
}

// --- coefficient laws -------------------------------------------------------------

// A column of the laws' linear fit: sensitivity column src of every trial,
// times the trial's factor g (factor < 0: times 1).
typedef struct law_col {
    int src, factor;
} law_col;

static double col_weight(const law_col *k, const dz_trial *t) { return k->factor < 0 ? 1 : dz_law_g(k->factor, &t->pat); }

int dz_screen_laws(dz_campaign *c, const int *idx, int nidx, const dz_params *p, const int (*laws)[2], int nlaws,
                   const dz_screen_opts *opts, dz_term_rank *out, dz_screen_info *info)
{
    dz_screen_opts o = opts ? *opts : dz_screen_opts_default();
    if (nidx < 1 || nlaws < 1) return tb_fail(TB_ERR_USAGE, "screen: %d trials and %d laws", nidx, nlaws);
    // Sensitivities: the four coefficients, then the model's own terms.
    const int ns = DZ_LAW_COEFS + p->fx.nterms;
    tb_sens_param par[DZ_LAW_COEFS + TB_MAX_TERMS];
    const tb_sens_kind kinds[DZ_LAW_COEFS] = {TB_SENS_CD, TB_SENS_KD, TB_SENS_CL, TB_SENS_TAIL_DEPTH};
    const double vals[DZ_LAW_COEFS] = {p->cd, p->kd, p->cl, p->tail_d};
    for (int i = 0; i < DZ_LAW_COEFS; i++) par[i] = (tb_sens_param){.kind = kinds[i], .scale = fabs(vals[i]) > 0 ? fabs(vals[i]) : 1};
    for (int k = 0; k < p->fx.nterms; k++) par[DZ_LAW_COEFS + k] = (tb_sens_param){.kind = TB_SENS_TERM, .term = p->fx.term[k], .scale = 1};
    // The columns refitted: the fitted coefficients, the own terms and laws; then the candidates.
    law_col cols[DZ_LAW_COEFS + TB_MAX_TERMS + DZ_LAW_COEFS * DZ_LAW_FACTORS + 64];
    const bool on[DZ_LAW_COEFS] = {o.fit_cd, o.fit_kd, o.fit_cl, o.fit_tail_depth};
    int nb = 0;
    for (int i = 0; i < DZ_LAW_COEFS; i++)
        if (on[i]) cols[nb++] = (law_col){i, -1};
    for (int k = 0; k < p->fx.nterms; k++) cols[nb++] = (law_col){DZ_LAW_COEFS + k, -1};
    for (int i = 0; i < DZ_LAW_COEFS; i++)
        for (int f = 0; f < DZ_LAW_FACTORS; f++)
            if (p->law[i][f] != 0) cols[nb++] = (law_col){i, f};
    if (nb + nlaws > (int)(sizeof cols / sizeof cols[0])) return tb_fail(TB_ERR_USAGE, "screen: %d laws", nlaws);
    for (int j = 0; j < nlaws; j++) cols[nb + j] = (law_col){laws[j][0], laws[j][1]};
    const int nc = nb + nlaws;
    screen_job *jobs = calloc((size_t)nidx, sizeof *jobs);
    double *G = calloc((size_t)nc * nc, sizeof *G), *b = calloc((size_t)nc, sizeof *b);
    tb_term *lib = calloc((size_t)nlaws, sizeof *lib);
    bool *in_model = calloc((size_t)nlaws, sizeof *in_model);
    int st = jobs && G && b && lib && in_model ? TB_OK : tb_fail(TB_ERR_NOMEM, "screen: out of memory");
    for (int i = 0; i < nidx && st == TB_OK; i++) {
        jobs[i].trial = idx[i];
        jobs[i].G = malloc((size_t)ns * ns * sizeof *jobs[i].G);
        jobs[i].b = malloc((size_t)ns * sizeof *jobs[i].b);
        if (!jobs[i].G || !jobs[i].b) st = tb_fail(TB_ERR_NOMEM, "screen: out of memory");
    }
    dz_screen_info inf = {.nsens = ns, .nsolves = nidx};
    if (st == TB_OK) {
        screen_ctx x = {.c = c, .p = p, .par = par, .ncol = ns, .jobs = jobs, .njobs = nidx};
        tb_parallel_for(x.njobs, c->threads, screen_job_run, &x);
        double rr = 0;
        int nloc = 0;
        for (int i = 0; i < nidx && st == TB_OK; i++) {
            if (jobs[i].st == TB_ERR_SOLVER) { // (as dz_screen_terms_ex)
                inf.nsolves--;
                continue;
            }
            if (jobs[i].st) {
                st = tb_fail(jobs[i].st, "%s", jobs[i].msg);
                break;
            }
            const dz_trial *t = &c->tr[idx[i]];
            for (int a = 0; a < nc; a++) {
                const double wa = col_weight(&cols[a], t);
                b[a] += wa * jobs[i].b[cols[a].src];
                for (int e = 0; e < nc; e++)
                    G[(size_t)a * nc + e] += wa * col_weight(&cols[e], t) * jobs[i].G[(size_t)cols[a].src * ns + cols[e].src];
            }
            rr += jobs[i].rr;
            inf.rss0 += jobs[i].rss0;
            inf.steps += jobs[i].steps;
            inf.nobs += 2 * t->n;
            nloc += jobs[i].nloc;
        }
        if (st == TB_OK && inf.nobs == 0)
            st = tb_fail(TB_ERR_SOLVER, "screen: the model could not be simulated on any of the %d trials", nidx);
        for (int j = 0; j < nlaws && st == TB_OK; j++) in_model[j] = p->law[laws[j][0]][laws[j][1]] != 0;
        double *db = st == TB_OK ? calloc((size_t)nlaws * (nb ? nb : 1), sizeof *db) : NULL;
        if (st == TB_OK && !db) st = tb_fail(TB_ERR_NOMEM, "screen: out of memory");
        if (st == TB_OK) st = rank_terms(G, b, rr, nc, nb, lib, nlaws, in_model, inf.nobs, nloc, false, out, &inf.rss_base_lin, db);
        for (int j = 0; j < nlaws && st == TB_OK; j++) { // the coefficients' shifts (the base columns of factor -1)
            memset(out[j].dbase, 0, sizeof out[j].dbase);
            for (int i = 0; i < nb; i++)
                if (cols[i].factor < 0 && cols[i].src < DZ_LAW_COEFS) out[j].dbase[cols[i].src] = db[(size_t)j * nb + i];
        }
        free(db);
    }
    if (info) *info = inf;
    for (int i = 0; i < nidx && jobs; i++) {
        free(jobs[i].G);
        free(jobs[i].b);
    }
    free(jobs);
    free(G);
    free(b);
    free(lib);
    free(in_model);
    return st;
}

int dz_refit_terms(dz_campaign *c, const int *idx, int nidx, const dz_params *p, int nbase, const dz_pdesc *base,
                   const dz_term_rank *rank, int nbest, int max_iter, dz_fit_result *res, dz_params *fitted)
{
    if (nbase < 0 || nbase + 1 > DZ_MAXP) return tb_fail(TB_ERR_USAGE, "screen: refit of %d base parameters", nbase);
    int best = -1;
    for (int i = 0; i < nbest; i++) {
        dz_params q = *p;
        tb_term t = rank[i].term;
        t.coef = rank[i].coef_lin;
        int st = tb_effects_add_term(&q.fx, &t);
        if (st) return st;
        int k = -1;
        for (int j = 0; j < q.fx.nterms; j++)
            if (tb_term_same(&q.fx.term[j], &t)) k = j;
        dz_pdesc d[DZ_MAXP];
        memcpy(d, base, (size_t)nbase * sizeof *d);
        // The coefficient in units of its linearised size; no bound (either sign is physical).
        double sc = fmax(fabs(rank[i].coef_lin), isfinite(rank[i].se_lin) ? 3 * rank[i].se_lin : 0);
        d[nbase] = (dz_pdesc){"coef", offsetof(dz_params, fx.term) + (size_t)k * sizeof(tb_term) + offsetof(tb_term, coef),
                              sc > 0 ? sc : 1e-3, -INFINITY, false};
        if ((st = dz_fit(c, idx, nidx, &q, nbase + 1, d, max_iter, &res[i]))) return st;
        fitted[i] = q;
        if (best < 0 || res[i].rss < res[best].rss) best = i;
    }
    return best < 0 ? tb_fail(TB_ERR_USAGE, "screen: nothing to refit") : best;
}

int dz_term_meaning(dz_campaign *c, const int *idx, int nidx, const dz_params *p, const tb_term *t, double coef, char *buf,
                    size_t cap)
{
    size_t tot = 0;
    for (int i = 0; i < nidx; i++) tot += c->tr[idx[i]].n;
    double *x = malloc((tot ? tot : 1) * TB_TERM_NVAR * sizeof *x), *ts = malloc(c->nmax * sizeof *ts);
    double *ys = malloc(c->nmax * TB_NSTATE_MAX * sizeof *ys);
    int st = x && ts && ys ? TB_OK : tb_fail(TB_ERR_NOMEM, "screen: out of memory");
    size_t nx = 0;
    tb_model m0;
    for (int i = 0; i < nidx && st == TB_OK; i++) {
        const dz_trial *tr = &c->tr[idx[i]];
        tb_model m;
        double y0[TB_NSTATE_MAX], y1[TB_NSTATE_MAX];
        tb_integrator *it = NULL;
        st = dz_trial_model(c, p, idx[i], &m, y0);
        if (i == 0) m0 = m;
        for (size_t k = 0; k < tr->n; k++) ts[k] = p->fx.timebase_scale * tr->t[k];
        if (st == TB_OK) st = dz_integrator(c, &m, &it);
        if (st == TB_OK) st = tb_integrator_run(it, 0, y0, ts[tr->n - 1], y1, (int)tr->n, ts, ys);
        for (size_t k = 0; k < tr->n && st == TB_OK; k++, nx++) tb_model_term_vars(&m, ts[k], ys + k * m.nstate, x + TB_TERM_NVAR * nx);
        tb_integrator_destroy(it);
    }
    if (st == TB_OK) tb_term_meaning(t, coef, &m0, (int)nx, x, buf, cap);
    free(x);
    free(ts);
    free(ys);
    return st;
}
