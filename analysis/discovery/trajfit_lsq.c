// The GSL nonlinear least-squares fit of discovery's trajectories: the
// problem's layout (global parameters, per-trial nuisances, prior rows of
// measured starts), its residuals and Jacobians (by CVODES sensitivities or
// forward differences), the solution's statistics, and the widening of
// priors the model cannot honour.
#include "trajfit_int.h"

#include "lsq_block.h"

#include <gsl/gsl_blas.h>
#include <gsl/gsl_linalg.h>
#include <gsl/gsl_matrix.h>
#include <gsl/gsl_permutation.h>
#include <gsl/gsl_multifit_nlinear.h>
#include <gsl/gsl_vector.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "parallel.h"
#include "tailbeat/sim.h"

// --- GSL fit -----------------------------------------------------------------

// Scale of a nuisance in the fit (x = value / scale), so that the
// forward-difference step (0.01 in x) is 0.6 deg, 0.1 mm/s or 0.06 deg/s.
static const double NU_SCALE[DZ_NNU] = {1.0, 0.01, 0.01, 0.1};
// Initial velocities are held within ten times anything the robot does
// (m/s, m/s, rad/s): a step far outside makes the integrator stall. The
// coordinate reflects at these bounds, as the globals' do at theirs. A
// clamp there was a trap: its column was zero, so a step that overshot it
// (an early fit of the paper's robot bending a trial's start) never came
// back, and the covariance of every later fit was singular. On synthetic
// windows of a robot already swimming most campaigns had trials stuck at
// u0 = -0.3 m/s, r0 = +-5 rad/s, and every candidate came out
// "confounded" (docs/design.md).
static const double NU_MAX[DZ_NNU] = {INFINITY, 0.3, 0.3, 5.0};

// The nuisance's value at x, and into *slope d v / d (x scale): +1, or -1
// on a reflected stretch.
static double nu_value_slope(int kind, double x, double *slope)
{
    const double v = x * NU_SCALE[kind], m = NU_MAX[kind];
    *slope = 1;
    if (!isfinite(m) || fabs(v) <= m) return v;
    double q = fmod(v + m, 4 * m); // reflections at both bounds: a triangle wave
    if (q < 0) q += 4 * m;
    if (q <= 2 * m) return q - m;
    *slope = -1;
    return 3 * m - q;
}

static double nu_value(int kind, double x)
{
    double slope;
    return nu_value_slope(kind, x, &slope);
}

typedef struct fitctx {
    dz_lsq_layout lay;    // first: the block solver reads it through the fdf's params (lsq_block.h)
    int *blk_start;       // its blocks: each fitted trial's nuisances
    dz_campaign *c;
    const int *idx;
    int nidx;
    dz_params base;       // values of the parameters that are not free
    int np;               // global parameters (x[0..np))
    const dz_pdesc *d;
    int nnu;              // nuisances (x[np..np+nnu)): trial nu_trial[i], kind nu_kind[i]
    int *nu_trial, *nu_kind;
    unsigned kinds;       // nuisance kinds present (bits)
    dz_nuis *nu;          // nsets * c->n nuisance arrays, one per parameter set
    size_t ntot;          // position residuals (the prior rows follow them)
    int nprior;           // prior rows: nuisance pr_nu[i] (index into nu_trial) against its measurement
    int *pr_nu;
    int nsets;            // 1 + 2 (np + DZ_NNU): the point and both sides of each column group
    dz_params *sets;      // parameter sets for the point and the Jacobian
    dz_job *jobs;         // nsets * nidx
    double *fd;           // nsets * ntot residuals
    double *xx, *xp, *xlast;
    bool have_last;
    double step;
    // Jacobians by sensitivities: per trial, its columns' parameter sets at
    // x + h (colp) and x - h (colm), and its rows of the Jacobian.
    const dz_params **colp, **colm;
    double *sjac;
    int max_iter;
    bool skip_jac;        // rss_only: the last iteration's Jacobian is not computed (J stays the one before)
    bool held[DZ_MAXP];   // globals held on a bound (their Jacobian columns zero: the steps leave them there)
    bool stalled;         // no step lowered the cost: bounds are held from farther (bound_crossed)
} fitctx;

double dz_param_upper(size_t off)
{
    if (off == offsetof(dz_params, tail_d) || off == offsetof(dz_params, tail_l)) return 0.2;
    if (off == offsetof(dz_params, m2_m1)) return 2.5;
    if (off == offsetof(dz_params, j3_m1)) return 1e-2;
    return INFINITY;
}

static double *slot(dz_params *p, const dz_pdesc *d) { return (double *)((char *)p + d->off); }

// The bounds of parameter d in its fit coordinate (the upper +inf when it has none).
static double coord_lo(const dz_pdesc *d) { return d->logc ? log(d->lo / d->scale) : d->lo / d->scale; }

static double coord_hi(const dz_pdesc *d)
{
    const double hi = dz_param_upper(d->off);
    if (!(isfinite(hi) && hi > d->lo)) return INFINITY;
    return d->logc ? log(hi / d->scale) : hi / d->scale;
}

// v reflected into [lo, hi] (hi +inf: at lo alone), and into *slope
// d result / d v: +1, or -1 on a reflected stretch.
static double triangle(double v, double lo, double hi, double *slope)
{
    if (!isfinite(hi)) {
        *slope = v < lo ? -1 : 1;
        return v < lo ? 2 * lo - v : v;
    }
    double w = 2 * (hi - lo), q = fmod(v - lo, w); // reflections at both bounds: a triangle wave
    if (q < 0) q += w;
    *slope = q <= w / 2 ? 1 : -1;
    return lo + (q <= w / 2 ? q : w - q);
}

// The coordinate x reflected into the parameter's bounds (in x).
static double fold(const dz_pdesc *d, double x, double *slope) { return triangle(x, coord_lo(d), coord_hi(d), slope); }

static double value_of(const dz_pdesc *d, double u) { return d->logc ? d->scale * exp(u) : u * d->scale; }

static double coord_of(const dz_pdesc *d, double v)
{
    if (!d->logc) return v / d->scale;
    return log((v > d->lo ? v : d->lo) / d->scale);
}

double dz_pdesc_unit(const dz_pdesc *d, double value) { return d->logc ? fabs(value) : d->scale; }

// A value's own reflection (coordinates that are values / scale), in the
// value's units: the same arithmetic to the last bit as ever, where fold's,
// in the coordinate, rounds otherwise below C_D's floor, and a real-shaped
// synthetic campaign's current candidate followed that rounding to a
// forecast of 2.04 instead of 2.56 mm (test_forecast.c).
static double reflect_value(const dz_pdesc *d, double x, double *slope)
{
    const double hi = dz_param_upper(d->off);
    return triangle(x * d->scale, d->lo, isfinite(hi) && hi > d->lo ? hi : INFINITY, slope);
}

static double natural(const dz_pdesc *d, double x)
{
    double slope;
    return d->logc ? value_of(d, fold(d, x, &slope)) : reflect_value(d, x, &slope);
}

// Parameter set s at x: globals into sets[s], nuisances into its own array.
static void set_params(fitctx *f, const double *x, int s)
{
    dz_params *p = &f->sets[s];
    *p = f->base;
    for (int i = 0; i < f->np; i++) *slot(p, &f->d[i]) = natural(&f->d[i], x[i]);
    if (!f->base.nu || !f->nu) return; // no nuisance fitted on these trials: the base's stand
    p->nu = f->nu + (size_t)s * (size_t)f->c->n;
    memcpy(p->nu, f->base.nu, (size_t)f->c->n * sizeof *p->nu);
    for (int i = 0; i < f->nnu; i++) p->nu[f->nu_trial[i]].v[f->nu_kind[i]] = nu_value(f->nu_kind[i], x[f->np + i]);
}

// Queues parameter set s on every trial of the fit (jobs from *nj on).
static void queue_set(fitctx *f, int s, int *nj)
{
    size_t off = (size_t)s * f->ntot;
    for (int i = 0; i < f->nidx; i++) {
        f->jobs[(*nj)++] = (dz_job){.p = &f->sets[s], .trial = f->idx[i], .res = f->fd + off};
        off += 2 * f->c->tr[f->idx[i]].n;
    }
}

// Runs the parameter sets [s0, s1) on every trial of the fit.
static void eval_range(fitctx *f, int s0, int s1)
{
    int nj = 0;
    for (int s = s0; s < s1; s++) queue_set(f, s, &nj);
    dz_run_jobs(f->c, f->jobs, nj);
}

// The fit's coordinates x of p: its free parameters and fitted nuisances, scaled.
static void start_x(const fitctx *f, const dz_params *p, gsl_vector *x)
{
    for (int i = 0; i < f->np; i++) gsl_vector_set(x, (size_t)i, coord_of(&f->d[i], *(const double *)((const char *)p + f->d[i].off)));
    for (int m = 0; m < f->nnu; m++)
        gsl_vector_set(x, (size_t)(f->np + m), p->nu[f->nu_trial[m]].v[f->nu_kind[m]] / NU_SCALE[f->nu_kind[m]]);
}

static void get_x(const fitctx *f, const gsl_vector *x, double *xx)
{
    for (int i = 0; i < f->np + f->nnu; i++) xx[i] = gsl_vector_get(x, (size_t)i);
}

// --- priors from measured columns ---------------------------------------------------
//
// A trial with a measured start (dz_trial.meas0) has, for each of its fitted
// u0, v0, r0, one residual row (value - measurement) sigma_pos / se_meas
// after the position residuals: a Gaussian prior of SD se_meas, weighted
// against positions of noise sigma_pos (the trial's noise_m), so that LM
// minimises the negative log posterior. The nuisance is then over ground
// per recorded second, the measurement's own frame (initial_state converts).

static int nu_prior_slot(const fitctx *f, int m)
{
    int q = f->nu_kind[m];
    if (q < DZ_NU_U || q > DZ_NU_R) return -1;
    const dz_trial *t = &f->c->tr[f->nu_trial[m]];
    return t->start == 'm' && t->meas0_se[q - DZ_NU_U] > 0 && t->noise_m > 0 ? q - DZ_NU_U : -1;
}

// The campaign's widening of every prior (1 until a fit finds the model
// cannot honour the measured starts; see widen_priors).
double dz_prior_scale(const dz_campaign *c) { return c->prior_scale > 1 ? c->prior_scale : 1; }

static double prior_weight(const fitctx *f, int m)
{
    const dz_trial *t = &f->c->tr[f->nu_trial[m]];
    return t->noise_m / (t->meas0_se[nu_prior_slot(f, m)] * dz_prior_scale(f->c));
}

// Lists the prior rows of the fitted nuisances.
static int list_priors(fitctx *f)
{
    f->nprior = 0;
    for (int m = 0; m < f->nnu; m++) f->nprior += nu_prior_slot(f, m) >= 0;
    if (f->nprior == 0) return TB_OK;
    f->pr_nu = malloc((size_t)f->nprior * sizeof *f->pr_nu);
    if (!f->pr_nu) return tb_fail(TB_ERR_NOMEM, "discover: out of memory for the priors");
    int i = 0;
    for (int m = 0; m < f->nnu; m++)
        if (nu_prior_slot(f, m) >= 0) f->pr_nu[i++] = m;
    return TB_OK;
}

// The prior rows at x, into fv[ntot ...].
static void prior_residuals(const fitctx *f, const double *x, gsl_vector *fv)
{
    for (int i = 0; i < f->nprior; i++) {
        int m = f->pr_nu[i];
        const dz_trial *t = &f->c->tr[f->nu_trial[m]];
        double v = nu_value(f->nu_kind[m], x[f->np + m]);
        gsl_vector_set(fv, f->ntot + (size_t)i, (v - t->meas0[nu_prior_slot(f, m)]) * prior_weight(f, m));
    }
}

// Their Jacobian: each row moves with its own nuisance only (linear, its
// sign turned where nu_value reflects).
static void prior_jacobian(const fitctx *f, const double *x, gsl_matrix *J)
{
    for (int i = 0; i < f->nprior; i++) {
        int m = f->pr_nu[i], q = f->nu_kind[m];
        double slope;
        nu_value_slope(q, x[f->np + m], &slope);
        const double d = slope * NU_SCALE[q] * prior_weight(f, m);
        gsl_matrix_set(J, f->ntot + (size_t)i, (size_t)(f->np + m), d);
    }
}

static int gsl_f(const gsl_vector *x, void *arg, gsl_vector *fv)
{
    fitctx *f = arg;
    get_x(f, x, f->xx);
    set_params(f, f->xx, 0);
    eval_range(f, 0, 1);
    for (size_t k = 0; k < f->ntot; k++) gsl_vector_set(fv, k, f->fd[k]);
    prior_residuals(f, f->xx, fv);
    memcpy(f->xlast, f->xx, (size_t)(f->np + f->nnu) * sizeof(double));
    f->have_last = true;
    return GSL_SUCCESS;
}

// Parameter set s at the point with column group g stepped by dx: global
// parameter g (g < np), else every trial's nuisance of kind g - np at once
// (each trial's residuals give its own column).
static void step_group(fitctx *f, int g, double dx, int s)
{
    memcpy(f->xp, f->xx, (size_t)(f->np + f->nnu) * sizeof(double));
    if (g < f->np) f->xp[g] += dx;
    else
        for (int i = 0; i < f->nnu; i++)
            if (f->nu_kind[i] == g - f->np) f->xp[f->np + i] += dx;
    set_params(f, f->xp, s);
}

#define SENS_H 1e-6 // the step, in the fit's scaled coordinates, of the models' central differences

// Parameter sets of the sensitivity Jacobian: 0 the point; 1 + i the plus
// side of column group i (the globals, then one per nuisance kind: every
// trial's nuisance of that kind moves at once, and each trial's own column
// reads its own), 1 + ngroups + i its minus side.
static int sens_set(const fitctx *f, int group, int minus) { return 1 + group + (minus ? f->np + DZ_NNU : 0); }

// The Jacobian by CVODES forward sensitivities, one solve per trial (no
// whole simulation per column). Non-zero when a trial's sensitivities
// cannot be had: the caller then takes forward differences.
static int jacobian_sens(fitctx *f, gsl_matrix *J)
{
    const int ng = f->np + DZ_NNU;
    if (!f->sjac) {
        f->sjac = malloc(f->ntot * (size_t)ng * sizeof *f->sjac);
        f->colp = malloc(2 * (size_t)f->nidx * (size_t)ng * sizeof *f->colp);
        if (!f->sjac || !f->colp) return 1;
        f->colm = f->colp + (size_t)f->nidx * (size_t)ng;
    }
    set_params(f, f->xx, 0);
    for (int g = 0; g < ng; g++) {
        if (g >= f->np && !(f->kinds & 1u << (g - f->np))) continue;
        step_group(f, g, SENS_H, sens_set(f, g, 0));
        step_group(f, g, -SENS_H, sens_set(f, g, 1));
    }
    size_t off = 0, joff = 0;
    int m = 0;
    for (int i = 0; i < f->nidx; i++) {
        const int tr = f->idx[i];
        const dz_params **cp = f->colp + (size_t)i * (size_t)ng, **cm = f->colm + (size_t)i * (size_t)ng;
        int nc = 0;
        for (int g = 0; g < f->np; g++, nc++) {
            cp[nc] = &f->sets[sens_set(f, g, 0)];
            cm[nc] = &f->sets[sens_set(f, g, 1)];
        }
        for (; m < f->nnu && f->nu_trial[m] == tr; m++, nc++) {
            cp[nc] = &f->sets[sens_set(f, f->np + f->nu_kind[m], 0)];
            cm[nc] = &f->sets[sens_set(f, f->np + f->nu_kind[m], 1)];
        }
        f->jobs[i] = (dz_job){.p = &f->sets[0], .trial = tr, .res = f->fd + off, .ncol = nc, .colp = cp, .colm = cm,
                              .h = SENS_H, .jac = f->sjac + joff};
        off += 2 * f->c->tr[tr].n;
        joff += 2 * f->c->tr[tr].n * (size_t)nc;
    }
    dz_run_jobs(f->c, f->jobs, f->nidx);
    for (int i = 0; i < f->nidx; i++)
        if (f->jobs[i].st) return 1;
    gsl_matrix_set_zero(J);
    off = 0;
    m = 0;
    for (int i = 0; i < f->nidx; i++) {
        const dz_job *jb = &f->jobs[i];
        const size_t n2 = 2 * f->c->tr[jb->trial].n;
        const int m0 = m;
        while (m < f->nnu && f->nu_trial[m] == jb->trial) m++;
        for (size_t k = 0; k < n2; k++) {
            const double *row = jb->jac + k * (size_t)jb->ncol;
            for (int g = 0; g < f->np; g++) gsl_matrix_set(J, off + k, (size_t)g, row[g]);
            for (int q = m0; q < m; q++) gsl_matrix_set(J, off + k, (size_t)(f->np + q), row[f->np + q - m0]);
        }
        off += n2;
    }
    return 0;
}

// A held global's column is zero: the damped steps then leave it where it
// is (its J^T f is 0), on its bound.
static void zero_held(const fitctx *f, gsl_matrix *J)
{
    for (int i = 0; i < f->np; i++)
        if (f->held[i]) {
            gsl_vector_view c = gsl_matrix_column(J, (size_t)i);
            gsl_vector_set_zero(&c.vector);
        }
}

// Forward differences. A global parameter moves every trial: one set each.
// A nuisance moves its own trial only: every trial's nuisance of one kind
// is stepped at once in set 1 + np + kind, and each trial's residuals there
// give its own column.
static int gsl_df(const gsl_vector *x, void *arg, gsl_matrix *J)
{
    fitctx *f = arg;
    if (f->skip_jac) return GSL_SUCCESS; // (nothing iterates from it)
    const int nx = f->np + f->nnu;
    get_x(f, x, f->xx);
    if (!f->c->jac_fd && jacobian_sens(f, J) == 0) {
        prior_jacobian(f, f->xx, J);
        zero_held(f, J);
        memcpy(f->xlast, f->xx, (size_t)nx * sizeof(double)); // set 0 now holds this point's residuals
        f->have_last = true;
        return GSL_SUCCESS;
    }
    bool same = f->have_last && memcmp(f->xx, f->xlast, (size_t)nx * sizeof(double)) == 0;
    set_params(f, f->xx, 0);
    for (int g = 0; g < f->np + DZ_NNU; g++)
        if (g < f->np || f->kinds & 1u << (g - f->np)) step_group(f, g, f->step, 1 + g);
    // Set 0 (the point) is kept when it is the last f call. Unused nuisance
    // sets run nothing new (their copies equal set 0 and are skipped below).
    // One batch for every column, so that the threads wait once per Jacobian.
    int nj = 0;
    for (int s = same ? 1 : 0; s < 1 + f->np; s++) queue_set(f, s, &nj);
    for (int q = 0; q < DZ_NNU; q++)
        if (f->kinds & 1u << q) queue_set(f, 1 + f->np + q, &nj);
    dz_run_jobs(f->c, f->jobs, nj);
    gsl_matrix_set_zero(J);
    for (int j = 0; j < f->np; j++) {
        const double *r1 = f->fd + (size_t)(1 + j) * f->ntot;
        for (size_t k = 0; k < f->ntot; k++) gsl_matrix_set(J, k, (size_t)j, (r1[k] - f->fd[k]) / f->step);
    }
    // Residual offset of each fitted trial.
    size_t off = 0;
    for (int i = 0; i < f->nidx; i++) {
        int tr = f->idx[i];
        size_t n2 = 2 * f->c->tr[tr].n;
        for (int m = 0; m < f->nnu; m++) {
            if (f->nu_trial[m] != tr) continue;
            const double *r1 = f->fd + (size_t)(1 + f->np + f->nu_kind[m]) * f->ntot;
            for (size_t k = off; k < off + n2; k++) gsl_matrix_set(J, k, (size_t)(f->np + m), (r1[k] - f->fd[k]) / f->step);
        }
        off += n2;
    }
    prior_jacobian(f, f->xx, J);
    zero_held(f, J);
    return GSL_SUCCESS;
}

int dz_count_nuis(const dz_campaign *c, const int *idx, int nidx, const dz_params *p)
{
    if (!p->nu) return 0;
    int n = 0;
    for (int i = 0; i < nidx; i++)
        for (int q = 0; q < DZ_NNU; q++) n += (c->tr[idx[i]].fit_nu >> q) & 1u;
    return n;
}

// Lists the fitted nuisances of the trials idx.
static int list_nuis(fitctx *f)
{
    f->nnu = dz_count_nuis(f->c, f->idx, f->nidx, &f->base);
    if (f->nnu == 0) return TB_OK;
    f->nu_trial = malloc((size_t)f->nnu * sizeof *f->nu_trial);
    f->nu_kind = malloc((size_t)f->nnu * sizeof *f->nu_kind);
    f->nu = malloc((size_t)f->nsets * (size_t)f->c->n * sizeof *f->nu);
    if (!f->nu_trial || !f->nu_kind || !f->nu) return tb_fail(TB_ERR_NOMEM, "discover: out of memory for the nuisances");
    int m = 0;
    for (int i = 0; i < f->nidx; i++)
        for (int q = 0; q < DZ_NNU; q++)
            if (f->c->tr[f->idx[i]].fit_nu & 1u << q) {
                f->nu_trial[m] = f->idx[i];
                f->nu_kind[m++] = q;
                f->kinds |= 1u << q;
            }
    return TB_OK;
}

static void fitctx_free(fitctx *f)
{
    free(f->sets);
    free(f->jobs);
    free(f->fd);
    free(f->xx);
    free(f->xp);
    free(f->xlast);
    free(f->nu_trial);
    free(f->nu_kind);
    free(f->nu);
    free(f->pr_nu);
    free(f->blk_start);
    free(f->sjac);
    free(f->colp);
}

// The Jacobian's column layout for the block solver: the globals, then one
// block per trial of its nuisances (list_nuis lists them trial by trial).
static int layout_blocks(fitctx *f)
{
    f->blk_start = malloc((size_t)(f->nnu + 1) * sizeof *f->blk_start);
    if (!f->blk_start) return tb_fail(TB_ERR_NOMEM, "discover: out of memory for the nuisances");
    int nb = 0;
    f->blk_start[0] = f->np;
    for (int m = 0; m < f->nnu; m++)
        if (m + 1 == f->nnu || f->nu_trial[m + 1] != f->nu_trial[m]) f->blk_start[++nb] = f->np + m + 1;
    f->lay = (dz_lsq_layout){.np = f->np, .nblocks = nb, .start = f->blk_start};
    return TB_OK;
}

static int fitctx_init(fitctx *f)
{
    int st = list_nuis(f);
    if (st == TB_OK) st = list_priors(f);
    if (st == TB_OK) st = layout_blocks(f);
    if (st) return st;
    const size_t nx = (size_t)(f->np + f->nnu) + 1;
    f->sets = calloc((size_t)f->nsets, sizeof *f->sets);
    f->jobs = calloc((size_t)f->nsets * (size_t)f->nidx, sizeof *f->jobs);
    f->fd = malloc((size_t)f->nsets * f->ntot * sizeof *f->fd);
    f->xx = calloc(nx, sizeof(double));
    f->xp = calloc(nx, sizeof(double));
    f->xlast = calloc(nx, sizeof(double));
    if (!f->sets || !f->jobs || !f->fd || !f->xx || !f->xp || !f->xlast)
        return tb_fail(TB_ERR_NOMEM, "discover: out of memory for a fit of %zu residuals", f->ntot);
    return TB_OK;
}

// Residual statistics and SEs at the solution.
// Fisher information (J^T J, scaled coordinates) of the np global
// parameters with the nuisances profiled out: the inverse of the globals'
// block of the covariance (the Schur complement of the nuisance block). With
// no nuisances, or a singular block, the globals' block of J^T J.
static void global_fisher(const gsl_matrix *cov, const gsl_matrix *JtJ, int np, double *out)
{
    for (int i = 0; i < np; i++)
        for (int k = 0; k < np; k++) out[i * np + k] = gsl_matrix_get(JtJ, (size_t)i, (size_t)k);
    if (np == 0 || cov->size1 == (size_t)np) return;
    gsl_matrix *b = gsl_matrix_alloc((size_t)np, (size_t)np), *inv = gsl_matrix_alloc((size_t)np, (size_t)np);
    gsl_permutation *perm = gsl_permutation_alloc((size_t)np);
    int sign = 0;
    if (b && inv && perm) {
        gsl_matrix_const_view g = gsl_matrix_const_submatrix(cov, 0, 0, (size_t)np, (size_t)np);
        gsl_matrix_memcpy(b, &g.matrix);
        if (gsl_linalg_LU_decomp(b, perm, &sign) == GSL_SUCCESS && fabs(gsl_linalg_LU_det(b, sign)) > 0 &&
            gsl_linalg_LU_invert(b, perm, inv) == GSL_SUCCESS) {
            bool finite = true;
            for (size_t k = 0; k < inv->size1 * inv->size2 && finite; k++) finite = isfinite(inv->data[k]);
            if (finite)
                for (int i = 0; i < np; i++)
                    for (int k = 0; k < np; k++) out[i * np + k] = gsl_matrix_get(inv, (size_t)i, (size_t)k);
        }
    }
    gsl_permutation_free(perm);
    gsl_matrix_free(inv);
    gsl_matrix_free(b);
}

// Offset of trial tr's residuals in the fit's residual vector.
static size_t trial_offset(const fitctx *f, int tr)
{
    size_t off = 0;
    for (int i = 0; i < f->nidx && f->idx[i] != tr; i++) off += 2 * f->c->tr[f->idx[i]].n;
    return off;
}

// Residual variance behind trial tr's nuisance SEs: the larger of the
// campaign's (s2) and the trial's own, each inflated by its residuals'
// autocorrelation (n / n_eff). A trial the model misfits has correlated
// residuals, and its nuisances (the phase above all) are then less well
// determined than the campaign's noise suggests: with s2 alone a held-out
// trial's phase came out 40 deg off with an SE of 4.5 deg.
static double nuisance_s2(const fitctx *f, const double *res, int tr, double s2)
{
    const size_t n = f->c->tr[tr].n;
    int k = 0;
    for (int m = 0; m < f->nnu; m++) k += f->nu_trial[m] == tr;
    double s0 = 0, s1 = 0, ss = 0;
    dz_acf_accumulate(res, n, &s0, &s1);
    for (size_t i = 0; i < 2 * n; i++) ss += res[i] * res[i];
    const double n2 = (double)(2 * n), dof = n2 - k - 3;
    if (!(dof > 0) || !(ss > 0)) return s2;
    const double ne = dz_n_eff(2 * n, s0 > 0 ? s1 / s0 : 0, k + 3);
    const double own = ss / dof * (ne > 0 ? n2 / ne : 1);
    return own > s2 ? own : s2;
}

// The residual variance behind the SEs, from the position residuals res
// and their RSS: RSS / (n - p - 3 per trial for its pose), times n / n_eff
// (the residuals' lag-1 autocorrelation into *rho1, the effective number of
// independent residuals into *n_eff). NAN without degrees of freedom.
static double sigma2(const fitctx *f, const double *res, double rss, double *rho1, double *n_eff)
{
    const int nx = f->np + f->nnu;
    double s0 = 0, s1 = 0;
    size_t off = 0;
    for (int i = 0; i < f->nidx; i++) {
        size_t n = f->c->tr[f->idx[i]].n;
        dz_acf_accumulate(res + off, n, &s0, &s1);
        off += 2 * n;
    }
    *rho1 = s0 > 0 ? s1 / s0 : 0;
    *n_eff = dz_n_eff(f->ntot, *rho1, nx + 3 * f->nidx);
    const double dof = (double)f->ntot - nx - 3.0 * f->nidx;
    return dof > 0 ? rss / dof * ((double)f->ntot / *n_eff) : NAN;
}

static void fit_stats(fitctx *f, gsl_multifit_nlinear_workspace *w, gsl_matrix *cov, gsl_matrix *JtJ, dz_params *p,
                      dz_fit_result *r)
{
    const int nx = f->np + f->nnu;
    const gsl_vector *fv = gsl_multifit_nlinear_residual(w);
    double rss = 0;
    // The RSS, nobs and the variance behind the SEs are the positions' alone:
    // the prior rows shape J (their information enters the covariance) but
    // are not observations of the model. So the RSS stays comparable with
    // dz_score's (held-out errors, the unknown-robot start), and the nested
    // tests, which still count every nuisance in k, stay valid: a prior only
    // shrinks its nuisance, which uses less than the one degree of freedom
    // charged for it (conservative).
    for (size_t k = 0; k < f->ntot; k++) rss += fv->data[k] * fv->data[k];
    for (int i = 0; i < f->nprior; i++) { // (value - measured) / sigma, sigma the measurement's own SE
        double z = fv->data[f->ntot + (size_t)i] / f->c->tr[f->nu_trial[f->pr_nu[i]]].noise_m * dz_prior_scale(f->c);
        r->prior_chi2 += z * z;
    }
    r->rss = rss;
    r->nobs = f->ntot;
    const double s2 = sigma2(f, fv->data, rss, &r->rho1, &r->n_eff);
    // J^T J and the covariance from J's non-zeros (the nuisance columns are
    // block-sparse): as gsl_multifit_nlinear_covar, without a QR of all of J.
    if (dz_lsq_covar(gsl_multifit_nlinear_jac(w), &f->lay, 1e-12, JtJ, cov) != GSL_SUCCESS) {
        gsl_matrix_set_all(cov, NAN);
        gsl_matrix_set_zero(JtJ);
    }
    r->s2 = s2;
    global_fisher(cov, JtJ, f->np, r->jtj);
    for (int i = 0; i < nx; i++) {
        double ci = gsl_matrix_get(cov, (size_t)i, (size_t)i);
        double se = ci > 0 && isfinite(ci) ? sqrt(s2 * ci) : INFINITY;
        if (i < f->np) {
            r->value[i] = natural(&f->d[i], f->xx[i]);
            r->se[i] = se * dz_pdesc_unit(&f->d[i], r->value[i]);
            r->vif[i] = ci * gsl_matrix_get(JtJ, (size_t)i, (size_t)i);
            if (!(ci > 0) || !isfinite(ci)) r->vif[i] = INFINITY;
        } else if (p->nu_se) {
            int m = i - f->np;
            double s2t = nuisance_s2(f, fv->data + trial_offset(f, f->nu_trial[m]), f->nu_trial[m], s2);
            p->nu_se[f->nu_trial[m]].v[f->nu_kind[m]] = (ci > 0 && isfinite(ci) ? sqrt(s2t * ci) : INFINITY) * NU_SCALE[f->nu_kind[m]];
        }
    }
}

// Writes the solution x into *p (globals and the fitted nuisances, phases
// wrapped to [0, 2 pi)).
static void store_solution(fitctx *f, dz_params *p)
{
    dz_nuis *nu = p->nu, *nu_se = p->nu_se;
    set_params(f, f->xx, 0);
    *p = f->sets[0];
    p->nu = nu;
    p->nu_se = nu_se;
    for (int m = 0; m < f->nnu; m++) {
        double v = nu_value(f->nu_kind[m], f->xx[f->np + m]);
        if (f->nu_kind[m] == DZ_NU_PHASE) v -= 2 * M_PI * floor(v / (2 * M_PI));
        nu[f->nu_trial[m]].v[f->nu_kind[m]] = v;
    }
}

// --- the convergence test ------------------------------------------------------
//
// GSL's driver stops on a relative step (xtol) or a scaled gradient (gtol)
// whose scales are the coordinates' own (its ftol test is not implemented):
// a step made tiny by a large damping passes xtol far from the minimum, and
// a fit that stops there is not converged in any sense its SEs could use.
// Whether a fit has converged is judged here by the Gauss-Newton decrement
// in the data's own units,
//
//     delta = g^T (J^T J)^-1 g / s^2,   g = J^T f,
//
// s^2 the residual variance behind the SEs the fit reports (sigma2: RSS /
// (n - p - 3 per trial) times n / n_eff, the autocorrelation-corrected
// sample size): the full Gauss-Newton step's length in those standard
// errors (its Mahalanobis norm under the covariance s^2 (J^T J)^-1).
// Converged when delta <= DZ_FIT_DECREMENT, no parameter then being further
// than sqrt(delta) of its reported SE from where the step would take it. In
// white-noise variances, RSS / (n - p), the test asked 0.1 of an SE that
// the output does not report: on the real trials, whose residuals have a
// lag-1 autocorrelation near 0.86 (n_eff / n = 0.08), it ran 6 of the 15
// candidates' fits to their caps at decrements of 0.01-0.05. Measured
// there: fits converged 120 -> 159 of 270, the same four steps with
// coefficients within 0.03 SE, 13 % less CPU.
//
// A parameter with a bound (a drag coefficient's floor, the tail depth's
// ceiling) whose Gauss-Newton step would take it past the bound is held
// there, and the decrement is the one left to the others: the first-order
// test of a minimum on the bound (a projected Newton step, Bertsekas). The
// fits' coordinates reflect at the bounds, so such a step is reflected back
// and the cost cannot fall: on the real trials most fits ended so, at their
// caps or stalled, with C_D on its floor and a decrement of 400-700 in its
// coordinate alone. A trial's starting velocities have bounds too (NU_MAX),
// and the test holds them the same way: on the scorecard's windows of a
// moving robot most nuisance fits that did not converge had a starting turn
// rate on its bound of +-5 rad/s, the cost rising along their Gauss-Newton
// step at every length from 1e-7 of it up (the reflection), the forecasts'
// first parts crawling along it to their caps of 150 iterations. The fit
// itself holds only globals (hold_more): held there too, a turn rate that
// touched its bound early stayed on it, and a servo lag's fit on the
// scorecard ended 8 % higher in RSS (tau 0.23 s for 0.3; 0.38 +- 0.06
// without).

#define DZ_FIT_DECREMENT 1e-2 // (0.1 SE)

#define NEAR_BOUND 1e-3 // (in the fit's coordinate: of the scale, or with logc relative): how near its bound a parameter is held on it

// The bound (the fit's coordinates) that the step dx of coordinate i at x
// would cross, when i is within NEAR_BOUND of it, or, for a coefficient in
// log coordinates or a nuisance once the fit has stalled (f->stalled),
// nearer to it than half the step: Levenberg-Marquardt creeps up to a bound
// that its steps push against and stalls short of it (an unknown robot's
// C_D at 1.14 times its floor, its step worth 86 SE). For a global in its
// value's own coordinates half a step can be far (a known robot's small
// campaign went to a coefficient's floor from afar, and its simulations
// crawled for minutes), so those are held from NEAR_BOUND alone. A
// nuisance's bounds are its starting velocities' (NU_MAX). NAN otherwise.
static double bound_crossed(const fitctx *f, int i, double x, double dx)
{
    double slope;
    if (i >= f->np) { // a nuisance
        const int q = f->nu_kind[i - f->np];
        const double m = NU_MAX[q];
        if (!isfinite(m)) return NAN;
        const double v = nu_value_slope(q, x, &slope), dv = slope * dx * NU_SCALE[q];
        const double near = f->stalled ? 0.5 * fabs(dv) : NEAR_BOUND * NU_SCALE[q];
        if (dv < 0 && v + dv < -m && v + m <= near) return -m / NU_SCALE[q];
        if (dv > 0 && v + dv > m && m - v <= near) return m / NU_SCALE[q];
        return NAN;
    }
    const dz_pdesc *d = &f->d[i];
    if (!d->logc) { // in the value's units (reflect_value)
        const double v = reflect_value(d, x, &slope), dv = slope * dx * d->scale, hi = dz_param_upper(d->off);
        const double near = NEAR_BOUND * d->scale; // (a stalled fit holds these no farther: above)
        if (dv < 0 && v + dv < d->lo && v - d->lo <= near) return d->lo / d->scale;
        if (dv > 0 && isfinite(hi) && v + dv > hi && hi - v <= near) return hi / d->scale;
        return NAN;
    }
    const double u = fold(d, x, &slope), du = slope * dx, lo = coord_lo(d), hi = coord_hi(d);
    const double near = f->stalled ? 0.5 * fabs(du) : NEAR_BOUND;
    if (du < 0 && u + du < lo && u - lo <= near) return lo;
    if (du > 0 && isfinite(hi) && u + du > hi && hi - u <= near) return hi;
    return NAN;
}

// The bound (the fit's coordinates) nearest global parameter i at x.
static double bound_near(const fitctx *f, int i, double x)
{
    const dz_pdesc *d = &f->d[i];
    double slope;
    if (!d->logc) {
        const double v = natural(d, x), hi = dz_param_upper(d->off);
        return isfinite(hi) && hi - v < v - d->lo ? hi / d->scale : d->lo / d->scale;
    }
    const double u = fold(d, x, &slope), lo = coord_lo(d), hi = coord_hi(d);
    return isfinite(hi) && hi - u < u - lo ? hi : lo;
}

// The Gauss-Newton step -s of the free coordinates when the coordinates
// marked in held are held: s = C_FF g_F - C_FH C_HH^-1 C_HF g_F, C =
// (J^T J)^-1 (the inverse of J^T J's free block, by its partition). A held
// coordinate whose column the fit has zeroed is already out of C (its row
// and column are 0: the covariance excludes a zero column), so only those
// held by the test enter C_HH. Into s[0..nx) (0 at the held ones); false
// when C_HH is singular or there is no memory for it.
static bool held_step(const gsl_matrix *cov, const double *g, const bool *held, size_t nx, double *s)
{
    int *hk = malloc(nx * sizeof *hk), k = 0;
    if (!hk) return false;
    for (size_t i = 0; i < nx; i++)
        if (held[i] && gsl_matrix_get(cov, i, i) != 0) hk[k++] = (int)i;
    for (size_t i = 0; i < nx; i++) { // C g_F
        const double *ci = cov->data + i * cov->tda;
        double a = 0;
        for (size_t m = 0; m < nx; m++)
            if (!held[m]) a += ci[m] * g[m];
        s[i] = a;
    }
    bool ok = true;
    if (k > 0) {
        double *chh = malloc((size_t)k * (size_t)(k + 1) * sizeof *chh), *y = chh ? chh + (size_t)k * k : NULL;
        ok = chh != NULL;
        for (int a = 0; ok && a < k; a++) {
            y[a] = s[hk[a]];
            for (int b = 0; b < k; b++) chh[a * k + b] = gsl_matrix_get(cov, (size_t)hk[a], (size_t)hk[b]);
        }
        if (ok) {
            gsl_matrix_view m = gsl_matrix_view_array(chh, (size_t)k, (size_t)k);
            gsl_vector_view yv = gsl_vector_view_array(y, (size_t)k);
            ok = gsl_linalg_cholesky_decomp1(&m.matrix) == GSL_SUCCESS && gsl_linalg_cholesky_svx(&m.matrix, &yv.vector) == GSL_SUCCESS;
        }
        for (size_t i = 0; ok && i < nx; i++) {
            double a = 0;
            for (int b = 0; b < k; b++) a += gsl_matrix_get(cov, i, (size_t)hk[b]) * y[b];
            s[i] -= a;
        }
        free(chh);
    }
    for (size_t i = 0; i < nx; i++)
        if (held[i]) s[i] = 0;
    free(hk);
    return ok;
}

// The decrement at the workspace's point, from its J and f and the
// covariance (J^T J)^-1 and position RSS that fit_stats computed there; g
// and s are scratch (nx each). hold (nx) comes in with the coordinates held
// in the fit, and those on a bound that their step would cross are held too
// (above). INFINITY when it cannot be had.
static double gn_decrement(const fitctx *f, gsl_multifit_nlinear_workspace *w, const gsl_matrix *cov, double rss,
                           double *g, double *s, bool *hold)
{
    const gsl_matrix *J = gsl_multifit_nlinear_jac(w);
    const gsl_vector *fv = gsl_multifit_nlinear_residual(w), *x = gsl_multifit_nlinear_position(w);
    const size_t nx = J->size2;
    double rho1, n_eff;
    const double s2 = sigma2(f, fv->data, rss, &rho1, &n_eff);
    if (!(s2 > 0) || !(rss > 0) || !isfinite(rss)) return INFINITY;
    memset(g, 0, nx * sizeof *g);
    for (size_t r = 0; r < J->size1; r++) { // J^T f over J's non-zeros
        const double *row = J->data + r * J->tda, fr = fv->data[r];
        if (fr != 0)
            for (size_t c = 0; c < nx; c++)
                if (row[c] != 0) g[c] += row[c] * fr;
    }
    for (size_t round = 0; round <= nx; round++) { // each round holds at least one more, or ends
        if (!held_step(cov, g, hold, nx, s)) return INFINITY;
        bool more = false;
        for (size_t i = 0; i < nx; i++)
            if (!hold[i] && isfinite(bound_crossed(f, (int)i, x->data[i], -s[i]))) hold[i] = more = true;
        if (!more) break;
    }
    double dec = 0;
    for (size_t i = 0; i < nx; i++)
        if (!hold[i]) dec += g[i] * s[i];
    dec /= s2;
    return isfinite(dec) && dec >= 0 ? dec : INFINITY;
}

// The decrement at the workspace's current point (its covariance into cov
// and J^T J into JtJ, scratch here); hold (nx) marks the coordinates it holds.
static double decrement_now(const fitctx *f, gsl_multifit_nlinear_workspace *w, gsl_matrix *cov, gsl_matrix *JtJ, double *g,
                            bool *hold)
{
    const gsl_vector *fv = gsl_multifit_nlinear_residual(w);
    double rss = 0;
    for (size_t k = 0; k < f->ntot; k++) rss += fv->data[k] * fv->data[k];
    memset(hold, 0, (size_t)(f->np + f->nnu) * sizeof *hold);
    memcpy(hold, f->held, (size_t)f->np * sizeof *hold);
    if (dz_lsq_covar(gsl_multifit_nlinear_jac(w), &f->lay, 1e-12, JtJ, cov) != GSL_SUCCESS) return INFINITY;
    return gn_decrement(f, w, cov, rss, g, g + cov->size1, hold);
}

// Holds on their bounds the globals that the test holds and the fit does
// not yet (the steps reflected at a bound cannot lower the cost, and LM
// stalled there): they move onto it and the fit restarts from there, their
// columns zero. False when there are none. (Nuisances are held by the test
// alone: above.)
static bool hold_more(fitctx *f, gsl_multifit_nlinear_workspace *w, gsl_multifit_nlinear_fdf *fdf, const bool *hold,
                      gsl_vector *xs)
{
    const gsl_vector *x = gsl_multifit_nlinear_position(w);
    bool more = false;
    gsl_vector_memcpy(xs, x);
    for (int i = 0; i < f->np; i++)
        if (hold[i] && !f->held[i]) {
            xs->data[i] = bound_near(f, i, x->data[i]);
            f->held[i] = more = true;
        }
    if (more) gsl_multifit_nlinear_init(xs, fdf, w);
    return more;
}

// Releases the globals the fit holds (their columns zero) whose
// Gauss-Newton step, with every column at the point, no longer crosses
// their bound: a coefficient held early, far from the minimum, can belong
// inside its bounds at the end (an active set, as in projected Newton
// methods). With none to release the columns are zeroed again and *dec is
// the test's decrement (the same as with them zero). True when it released
// any: the fit goes on from the same point.
static bool release_held(fitctx *f, gsl_multifit_nlinear_workspace *w, gsl_multifit_nlinear_fdf *fdf, gsl_matrix *cov,
                         gsl_matrix *JtJ, double *g, gsl_vector *xs, bool *hold, double *dec)
{
    bool any = false, was[DZ_MAXP];
    for (int i = 0; i < f->np; i++) any = any || f->held[i];
    if (!any || f->skip_jac) return false;
    gsl_matrix *J = (gsl_matrix *)gsl_multifit_nlinear_jac(w);
    memcpy(was, f->held, sizeof was);
    memset(f->held, 0, sizeof f->held);
    gsl_df(gsl_multifit_nlinear_position(w), f, J);
    const double d = decrement_now(f, w, cov, JtJ, g, hold); // holds from scratch
    bool released = false;
    for (int i = 0; i < f->np; i++) released = released || (was[i] && !hold[i]);
    if (!released || !isfinite(d)) {
        memcpy(f->held, was, sizeof was);
        zero_held(f, J);
        *dec = decrement_now(f, w, cov, JtJ, g, hold);
        return false;
    }
    for (int i = 0; i < f->np; i++) f->held[i] = was[i] && hold[i];
    gsl_vector_memcpy(xs, gsl_multifit_nlinear_position(w));
    gsl_multifit_nlinear_init(xs, fdf, w);
    return true;
}

#define MAX_RELEASES 3 // release rounds per fit

// Iterations from the workspace's point until the decrement test passes
// (GSL_SUCCESS), the cap (GSL_CONTINUE), or no step that lowers the cost
// can be found (GSL_ENOPROG); at a pass or a stall with coordinates held,
// those that belong inside their bounds are released and the fit goes on
// (release_held). GSL's own step test (a relative step below xtol) passed
// after one damped step, far from the minimum: a fit stopped there at a
// decrement of 5000, and its refit from the same point went 6 times lower
// in RSS. *iter counts the iterations (a restart on a bound or a release
// counts as one); *dec is the decrement at the point they end on (INFINITY
// where its Jacobian was skipped), and hold the coordinates its test held
// there (nx); xs is scratch of the position's size.
static int iterate(fitctx *f, gsl_multifit_nlinear_workspace *w, gsl_multifit_nlinear_fdf *fdf, gsl_matrix *cov,
                   gsl_matrix *JtJ, double *g, gsl_vector *xs, double tol, int cap, int *iter, double *dec, bool *hold)
{
    *dec = decrement_now(f, w, cov, JtJ, g, hold);
    int gs = *dec <= tol ? GSL_SUCCESS : GSL_CONTINUE;
    for (int releases = 0;; releases++) {
        while (gs != GSL_SUCCESS && *iter < cap) {
            if (hold_more(f, w, fdf, hold, xs)) {
                ++*iter;
            } else {
                if (gs == GSL_ENOPROG) { // stalled: a bound it creeps up to, held from farther
                    f->stalled = true;
                    *dec = decrement_now(f, w, cov, JtJ, g, hold);
                    f->stalled = false;
                    if (hold_more(f, w, fdf, hold, xs)) {
                        ++*iter;
                        *dec = decrement_now(f, w, cov, JtJ, g, hold);
                        gs = *dec <= tol ? GSL_SUCCESS : GSL_CONTINUE;
                        continue;
                    }
                }
                if (gs != GSL_CONTINUE) break; // stalled, nothing more to hold (the point is the last one's: *dec stands)
                f->skip_jac = f->c->rss_only && *iter + 1 >= cap; // the last Jacobian would serve only the SEs
                gs = gsl_multifit_nlinear_iterate(w);
                if (gs != GSL_SUCCESS && gs != GSL_ENOPROG) break;
                ++*iter;
                if (gs == GSL_ENOPROG && f->skip_jac) break;
            }
            *dec = f->skip_jac ? INFINITY : decrement_now(f, w, cov, JtJ, g, hold);
            gs = *dec <= tol ? GSL_SUCCESS : gs == GSL_ENOPROG ? GSL_ENOPROG : GSL_CONTINUE;
        }
        if (!(gs == GSL_SUCCESS || gs == GSL_ENOPROG) || *iter >= cap || releases >= MAX_RELEASES ||
            !release_held(f, w, fdf, cov, JtJ, g, xs, hold, dec))
            break;
        ++*iter;
        *dec = decrement_now(f, w, cov, JtJ, g, hold);
        gs = *dec <= tol ? GSL_SUCCESS : GSL_CONTINUE;
    }
    return gs;
}

int dz_fit_once(dz_campaign *c, const int *idx, int nidx, dz_params *p, int np, const dz_pdesc *d, int max_iter,
                    dz_fit_result *r)
{
    memset(r, 0, sizeof *r);
    r->np = np;
    fitctx f = {.c = c, .idx = idx, .nidx = nidx, .base = *p, .np = np, .d = d, .step = 1e-2, .nsets = 1 + 2 * (np + DZ_NNU)};
    for (int i = 0; i < nidx; i++) f.ntot += 2 * c->tr[idx[i]].n;
    int nnu = dz_count_nuis(c, idx, nidx, p);
    if (np < 0 || np > DZ_MAXP || nidx < 1 || np + nnu < 1)
        return tb_fail(TB_ERR_USAGE, "discover: fit of %d parameters and %d nuisances on %d trials", np, nnu, nidx);
    if (f.ntot <= (size_t)(np + nnu + 3 * nidx))
        return tb_fail(TB_ERR_INPUT, "discover: too few samples (%zu) for %d parameters and %d nuisances", f.ntot, np, nnu);
    const size_t nx = (size_t)(np + nnu);
    gsl_multifit_nlinear_workspace *w = NULL;
    gsl_matrix *cov = gsl_matrix_alloc(nx, nx);
    gsl_matrix *JtJ = gsl_matrix_alloc(nx, nx);
    gsl_vector *x0 = gsl_vector_alloc(nx);
    int st = fitctx_init(&f);
    if (st == TB_OK && (!cov || !JtJ || !x0)) st = tb_fail(TB_ERR_NOMEM, "discover: out of memory for a fit of %zu residuals", f.ntot);
    if (st) goto done;
    r->n_nuis = f.nnu;
    r->n_prior = f.nprior;
    start_x(&f, p, x0);
    gsl_multifit_nlinear_fdf fdf = {.f = gsl_f, .df = gsl_df, .fvv = NULL, .n = f.ntot + (size_t)f.nprior, .p = nx, .params = &f};
    gsl_multifit_nlinear_parameters prm = gsl_multifit_nlinear_default_parameters();
    // Levenberg-Marquardt in Moré's scaled trust region. The double dogleg
    // converged where LM crawled (three synthetic trials: 16 iterations
    // against 300 at 1.5 times the minimum's RSS), but on campaigns whose
    // truth is known it ended short of it (a hidden tail gain 0.714 +- 0.001
    // for 0.7; a side force named sway: alpha^2 for sway: 1), where LM
    // recovers them (docs/design.md, "Why the fits stopped short").
    prm.trs = gsl_multifit_nlinear_trs_lm;
    prm.scale = gsl_multifit_nlinear_scale_more;
    prm.solver = dz_lsq_block_solver; // the Gauss-Newton steps, using the block-sparse nuisances
    w = gsl_multifit_nlinear_alloc(gsl_multifit_nlinear_trust, &prm, f.ntot + (size_t)f.nprior, nx);
    if (!w) {
        st = tb_fail(TB_ERR_NOMEM, "discover: out of memory for the least-squares workspace");
        goto done;
    }
    double *g = malloc(2 * nx * sizeof *g); // J^T f, then the step (gn_decrement)
    gsl_vector *xs = gsl_vector_alloc(nx);
    if (!g || !xs) {
        free(g);
        if (xs) gsl_vector_free(xs);
        st = tb_fail(TB_ERR_NOMEM, "discover: out of memory for a fit of %zu residuals", f.ntot);
        goto done;
    }
    gsl_multifit_nlinear_init(x0, &fdf, w);
    f.max_iter = max_iter > 0 ? max_iter : 1;
    int iter = 0;
    bool *hold = calloc(nx, sizeof *hold); // the test's holds
    if (!hold) {
        free(g);
        gsl_vector_free(xs);
        st = tb_fail(TB_ERR_NOMEM, "discover: out of memory for a fit of %zu residuals", f.ntot);
        goto done;
    }
    const int gs = iterate(&f, w, &fdf, cov, JtJ, g, xs, DZ_FIT_DECREMENT, f.max_iter, &iter, &r->decrement, hold);
    bool zeroed = false;
    for (size_t i = 0; i < nx; i++) { // (hold includes the fit's own holds, which are globals)
        const bool fit_held = i < (size_t)np && f.held[i];
        zeroed = zeroed || fit_held;
        r->held_at_bound += gs == GSL_SUCCESS ? hold[i] : fit_held;
    }
    free(hold);
    if (zeroed) { // the SEs from every column at the solution, the held ones too
        memset(f.held, 0, sizeof f.held);
        f.skip_jac = false;
        gsl_df(gsl_multifit_nlinear_position(w), &f, (gsl_matrix *)gsl_multifit_nlinear_jac(w));
    }
    free(g);
    gsl_vector_free(xs);
    r->iterations = iter;
    get_x(&f, gsl_multifit_nlinear_position(w), f.xx);
    fit_stats(&f, w, cov, JtJ, p, r);
    store_solution(&f, p);
    r->converged = r->decrement <= DZ_FIT_DECREMENT;
    r->status = r->converged ? GSL_SUCCESS : gs == GSL_SUCCESS ? GSL_CONTINUE : gs;
done:
    if (w) gsl_multifit_nlinear_free(w);
    if (cov) gsl_matrix_free(cov);
    if (JtJ) gsl_matrix_free(JtJ);
    if (x0) gsl_vector_free(x0);
    fitctx_free(&f);
    return st;
}

tb_status dz_fit_jacobian(dz_campaign *c, const int *idx, int nidx, const dz_params *p, int np, const dz_pdesc *d,
                          double fd_step, gsl_matrix **J)
{
    *J = NULL;
    fitctx f = {.c = c, .idx = idx, .nidx = nidx, .base = *p, .np = np, .d = d, .step = fd_step, .nsets = 1 + 2 * (np + DZ_NNU)};
    for (int i = 0; i < nidx; i++) f.ntot += 2 * c->tr[idx[i]].n;
    if (np < 0 || np > DZ_MAXP || nidx < 1) return tb_fail(TB_ERR_USAGE, "discover: Jacobian of %d parameters on %d trials", np, nidx);
    int st = fitctx_init(&f);
    const size_t nx = (size_t)(np + f.nnu);
    gsl_vector *x = st == TB_OK && nx > 0 ? gsl_vector_alloc(nx) : NULL;
    if (st == TB_OK && x) *J = gsl_matrix_alloc(f.ntot + (size_t)f.nprior, nx);
    if (st == TB_OK && (!x || !*J)) st = tb_fail(TB_ERR_NOMEM, "discover: out of memory for a Jacobian");
    if (st == TB_OK) {
        start_x(&f, p, x);
        const bool fd0 = c->jac_fd;
        c->jac_fd = fd_step != 0;
        get_x(&f, x, f.xx);
        if (fd_step != 0) {
            set_params(&f, f.xx, 0);
            eval_range(&f, 0, 1); // the point, which the forward differences take from the last f call
            memcpy(f.xlast, f.xx, nx * sizeof(double));
            f.have_last = true;
            gsl_df(x, &f, *J);
        } else if (jacobian_sens(&f, *J)) {
            st = tb_fail(TB_ERR_SOLVER, "discover: the sensitivities of a trial failed");
        } else {
            prior_jacobian(&f, f.xx, *J);
        }
        c->jac_fd = fd0;
    }
    if (x) gsl_vector_free(x);
    if (st && *J) {
        gsl_matrix_free(*J);
        *J = NULL;
    }
    fitctx_free(&f);
    return st;
}

#define PRIOR_GROSS 36.0 // mean squared prior z beyond which the model cannot honour the measured starts

// After a fit: priors that the model misses by more than 6 of their SEs on
// average (chi^2 / n above 36) say that the model cannot follow the measured
// instantaneous state at all (a robot whose surge and yaw oscillate within a
// beat more than the model's), and held to their SEs the fits go to a worse
// optimum. Every prior of the campaign is then widened by the Birge ratio
// sqrt(chi^2 / n), once. A model that only lacks an
// effect misses them by less (a base model bent to mimic a current: chi^2 / n
// 2-13), and keeps them at their SEs: they are what reveals the current.
bool dz_widen_priors(dz_campaign *c, const dz_fit_result *r)
{
    if (r->n_prior == 0 || c->prior_scale > 1) return false;
    const double b = r->prior_chi2 / r->n_prior;
    if (!(b > PRIOR_GROSS)) return false;
    c->prior_scale = sqrt(b);
    return true;
}

