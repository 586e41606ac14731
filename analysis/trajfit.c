// Whole-trajectory model fits for discovery.
//
// A trial is simulated from rest (or its measured initial body velocities)
// at the origin with heading 0, in water-relative coordinates; with a current
// c the pool-frame track is P0 + R(theta) w(tau) + c tau, where tau = scale t
// is true time since t_start. The pose (P0, theta) is eliminated in closed
// form (2-D Procrustes), so the fit is over the model parameters only
// (variable projection); the Jacobian is by forward differences over whole
// simulations, with steps far above the integrator's error.
#include "trajfit.h"

#include <gsl/gsl_blas.h>
#include <gsl/gsl_matrix.h>
#include <gsl/gsl_multifit_nlinear.h>
#include <gsl/gsl_vector.h>
#include <math.h>
#include <pthread.h>
#include <stdlib.h>
#include <string.h>

#include "tailbeat/sim.h"

#define DZ_PENALTY 1.0 // m, residual of a failed simulation

// Per-thread buffers, sized for the largest trial.
typedef struct work {
    double *ts, *ys;
} work;

static void model_for(const dz_campaign *c, const dz_params *p, const dz_trial *t, tb_model *m, tb_status *st)
{
    tb_robot rb = c->robot;
    rb.cd = p->cd;
    rb.kd_kgm2 = p->kd;
    rb.cl_beta = p->cl;
    rb.tail_depth_m = p->tail_d;
    // Unknown mass: the surge mass stays, the others follow the fitted ratios.
    const double m1 = rb.mass_kg + rb.added_mass_x_kg;
    if (p->m2_m1 > 0) rb.added_mass_y_kg = p->m2_m1 * m1 - rb.mass_kg;
    if (p->j3_m1 > 0) { // body and added inertia keep the robot's proportion
        double f = p->j3_m1 * m1 / (rb.inertia_kgm2 + rb.added_inertia_kgm2);
        rb.inertia_kgm2 *= f;
        rb.added_inertia_kgm2 *= f;
    }
    if (p->tail_l > 0) rb.tail_length_m = p->tail_l;
    tb_model_opts o = tb_model_opts_default();
    o.fx = p->fx;
    // The track is simulated in the water's frame; the current's drift is
    // added in the pool frame after the alignment (see run_one).
    o.fx.current_vx_mps = o.fx.current_vy_mps = 0;
    *st = tb_model_init(m, &rb, &t->pat, &o);
}

static void penalise(dz_job *j, const dz_trial *t)
{
    if (j->res)
        for (size_t k = 0; k < 2 * t->n; k++) j->res[k] = DZ_PENALTY;
    j->ss = 2.0 * (double)t->n * DZ_PENALTY * DZ_PENALTY;
}

// Procrustes: q_k = meas_k - c tau_k against the model's w_k.
void dz_rigid_align(const dz_trial *t, const double *ts, double cx, double cy, const double *X, const double *Y,
                    size_t stride, double *th, double *px, double *py)
{
    double qx = 0, qy = 0, wx = 0, wy = 0;
    const double n = (double)t->n;
    for (size_t k = 0; k < t->n; k++) {
        qx += t->x[k] - cx * ts[k];
        qy += t->y[k] - cy * ts[k];
        wx += X[k * stride];
        wy += Y[k * stride];
    }
    qx /= n; qy /= n; wx /= n; wy /= n;
    double sc = 0, ss = 0;
    for (size_t k = 0; k < t->n; k++) {
        double ax = X[k * stride] - wx, ay = Y[k * stride] - wy;
        double bx = t->x[k] - cx * ts[k] - qx, by = t->y[k] - cy * ts[k] - qy;
        sc += ax * bx + ay * by;
        ss += ax * by - ay * bx;
    }
    *th = atan2(ss, sc);
    double ct = cos(*th), sn = sin(*th);
    *px = qx - (ct * wx - sn * wy);
    *py = qy - (sn * wx + ct * wy);
}

static void run_one(dz_campaign *c, dz_job *j, work *w)
{
    const dz_trial *t = &c->tr[j->trial];
    tb_model m;
    tb_status st;
    model_for(c, j->p, t, &m, &st);
    tb_integrator *it = NULL;
    if (st == TB_OK) st = tb_integrator_create(&m, c->rtol, c->rtol * 1e-3, &it);
    const double scale = j->p->fx.timebase_scale;
    const double cx = j->p->fx.current_vx_mps, cy = j->p->fx.current_vy_mps;
    const int ns = m.nstate;
    if (st == TB_OK) {
        for (size_t k = 0; k < t->n; k++) w->ts[k] = scale * t->t[k];
        double y0[TB_NSTATE_MAX] = {0}, y1[TB_NSTATE_MAX];
        memcpy(y0 + 3, t->uvr0, sizeof t->uvr0);
        if (ns == 7) y0[6] = tb_model_tail_periodic(&m, 0); // tail already beating, as without servo lag
        st = tb_integrator_run(it, 0, y0, w->ts[t->n - 1], y1, (int)t->n, w->ts, w->ys);
    }
    tb_integrator_destroy(it);
    j->st = st;
    if (st != TB_OK) {
        penalise(j, t);
        return;
    }
    double th, px, py;
    dz_rigid_align(t, w->ts, cx, cy, w->ys, w->ys + 1, (size_t)ns, &th, &px, &py);
    const double ct = cos(th), st_ = sin(th);
    double sum = 0;
    for (size_t k = 0; k < t->n; k++) {
        double X = w->ys[k * ns], Y = w->ys[k * ns + 1];
        double mx = px + ct * X - st_ * Y + cx * w->ts[k];
        double my = py + st_ * X + ct * Y + cy * w->ts[k];
        double rx = t->x[k] - mx, ry = t->y[k] - my;
        sum += rx * rx + ry * ry;
        if (j->res) {
            j->res[2 * k] = rx;
            j->res[2 * k + 1] = ry;
        }
        if (j->track) {
            j->track->x[k] = mx;
            j->track->y[k] = my;
            j->track->psi[k] = w->ys[k * ns + 2] + th;
            j->track->u[k] = w->ys[k * ns + 3];
            j->track->r[k] = w->ys[k * ns + 5] * scale; // per recorded second
        }
    }
    if (j->track) {
        j->track->theta = th;
        j->track->px = px;
        j->track->py = py;
    }
    j->ss = sum;
}

typedef struct pool {
    dz_campaign *c;
    dz_job *jobs;
    int njobs, next;
    long nsim;
    pthread_mutex_t lock;
} pool;

static void *worker(void *arg)
{
    pool *pl = arg;
    work w = {0};
    w.ts = malloc(pl->c->nmax * sizeof *w.ts);
    w.ys = malloc(pl->c->nmax * TB_NSTATE_MAX * sizeof *w.ys);
    for (;;) {
        pthread_mutex_lock(&pl->lock);
        int k = pl->next < pl->njobs ? pl->next++ : -1;
        if (k >= 0) pl->nsim++;
        pthread_mutex_unlock(&pl->lock);
        if (k < 0) break;
        if (!w.ts || !w.ys) {
            pl->jobs[k].st = tb_fail(TB_ERR_NOMEM, "discover: out of memory");
            penalise(&pl->jobs[k], &pl->c->tr[pl->jobs[k].trial]);
            continue;
        }
        run_one(pl->c, &pl->jobs[k], &w);
    }
    free(w.ts);
    free(w.ys);
    return NULL;
}

void dz_run_jobs(dz_campaign *c, dz_job *jobs, int njobs)
{
    pool pl = {.c = c, .jobs = jobs, .njobs = njobs, .next = 0, .nsim = 0};
    pthread_mutex_init(&pl.lock, NULL);
    int nt = c->threads < 1 ? 1 : c->threads > 16 ? 16 : c->threads;
    if (nt > njobs) nt = njobs;
    pthread_t th[16];
    int started = 0;
    for (int i = 1; i < nt; i++)
        if (pthread_create(&th[started], NULL, worker, &pl) == 0) started++;
    worker(&pl);
    for (int i = 0; i < started; i++) pthread_join(th[i], NULL);
    pthread_mutex_destroy(&pl.lock);
    c->nsim += pl.nsim;
}

double dz_n_eff(size_t n, double rho1, int k)
{
    double r = rho1 < 0 ? 0 : rho1 > 0.999 ? 0.999 : rho1;
    double ne = (double)n * (1 - r) / (1 + r);
    double lo = (double)k + 10;
    return ne < lo ? (lo < (double)n ? lo : (double)n) : ne;
}

// Lag-1 autocorrelation of residual streams laid out trial by trial (x, y
// interleaved): pairs (k, k+1) within a trial, each coordinate separately.
static void acf_accumulate(const double *res, size_t n, double *s0, double *s1)
{
    for (size_t k = 0; k < n; k++) {
        for (int d = 0; d < 2; d++) {
            double a = res[2 * k + d];
            *s0 += a * a;
            if (k + 1 < n) *s1 += a * res[2 * (k + 1) + d];
        }
    }
}

int dz_score(dz_campaign *c, const int *idx, int nidx, const dz_params *p, double *ss, size_t *nsamp, double *rho1)
{
    dz_job *jobs = calloc((size_t)nidx, sizeof *jobs);
    double *res = NULL;
    size_t tot = 0;
    for (int i = 0; i < nidx; i++) tot += c->tr[idx[i]].n;
    res = malloc(2 * (tot ? tot : 1) * sizeof *res);
    if (!jobs || !res) {
        free(jobs);
        free(res);
        return tb_fail(TB_ERR_NOMEM, "discover: out of memory");
    }
    size_t off = 0;
    for (int i = 0; i < nidx; i++) {
        jobs[i] = (dz_job){.p = p, .trial = idx[i], .res = res + 2 * off};
        off += c->tr[idx[i]].n;
    }
    dz_run_jobs(c, jobs, nidx);
    double s = 0, s0 = 0, s1 = 0;
    int st = TB_OK;
    off = 0;
    for (int i = 0; i < nidx; i++) {
        s += jobs[i].ss;
        if (jobs[i].st && !st) st = jobs[i].st;
        acf_accumulate(res + 2 * off, c->tr[idx[i]].n, &s0, &s1);
        off += c->tr[idx[i]].n;
    }
    *ss = s;
    *nsamp = tot;
    if (rho1) *rho1 = s0 > 0 ? s1 / s0 : 0;
    free(jobs);
    free(res);
    return st;
}

// --- GSL fit -----------------------------------------------------------------

typedef struct fitctx {
    dz_campaign *c;
    const int *idx;
    int nidx;
    dz_params base;       // values of the parameters that are not free
    int np;
    const dz_pdesc *d;
    size_t ntot;          // residuals
    dz_params *sets;      // np + 1 parameter sets for the Jacobian
    dz_job *jobs;         // (np + 1) * nidx
    double *fd;           // (np + 1) * ntot residuals
    double xlast[DZ_MAXP];
    bool have_last;
    double step;
} fitctx;

double dz_param_upper(size_t off)
{
    if (off == offsetof(dz_params, tail_d) || off == offsetof(dz_params, tail_l)) return 0.2;
    if (off == offsetof(dz_params, m2_m1)) return 2.5;
    if (off == offsetof(dz_params, j3_m1)) return 1e-2;
    return INFINITY;
}

static double *slot(dz_params *p, const dz_pdesc *d) { return (double *)((char *)p + d->off); }

static double natural(const dz_pdesc *d, double x)
{
    double v = x * d->scale;
    const double hi = dz_param_upper(d->off);
    if (!(isfinite(hi) && hi > d->lo)) return v < d->lo ? 2 * d->lo - v : v;
    double w = 2 * (hi - d->lo), q = fmod(v - d->lo, w); // reflections at both bounds: a triangle wave
    if (q < 0) q += w;
    return d->lo + (q <= w / 2 ? q : w - q);
}

static void set_params(const fitctx *f, const double *x, dz_params *p)
{
    *p = f->base;
    for (int i = 0; i < f->np; i++) *slot(p, &f->d[i]) = natural(&f->d[i], x[i]);
}

// Evaluates the residuals of `nsets` parameter sets into f->fd.
static void eval_sets(fitctx *f, int nsets)
{
    size_t off = 0;
    for (int s = 0; s < nsets; s++) {
        off = (size_t)s * f->ntot;
        for (int i = 0; i < f->nidx; i++) {
            f->jobs[s * f->nidx + i] = (dz_job){.p = &f->sets[s], .trial = f->idx[i], .res = f->fd + off};
            off += 2 * f->c->tr[f->idx[i]].n;
        }
    }
    dz_run_jobs(f->c, f->jobs, nsets * f->nidx);
}

static int gsl_f(const gsl_vector *x, void *arg, gsl_vector *fv)
{
    fitctx *f = arg;
    double xx[DZ_MAXP] = {0};
    for (int i = 0; i < f->np; i++) xx[i] = gsl_vector_get(x, (size_t)i);
    set_params(f, xx, &f->sets[0]);
    eval_sets(f, 1);
    for (size_t k = 0; k < f->ntot; k++) gsl_vector_set(fv, k, f->fd[k]);
    memcpy(f->xlast, xx, (size_t)f->np * sizeof(double));
    f->have_last = true;
    return GSL_SUCCESS;
}

static int gsl_df(const gsl_vector *x, void *arg, gsl_matrix *J)
{
    fitctx *f = arg;
    double xx[DZ_MAXP] = {0};
    for (int i = 0; i < f->np; i++) xx[i] = gsl_vector_get(x, (size_t)i);
    bool same = f->have_last && memcmp(xx, f->xlast, (size_t)f->np * sizeof(double)) == 0;
    // Set 0 is the point itself (re-evaluated unless it is the last f call).
    int first = same ? 1 : 0;
    set_params(f, xx, &f->sets[0]);
    for (int j = 0; j < f->np; j++) {
        double xp[DZ_MAXP];
        memcpy(xp, xx, sizeof xp);
        xp[j] += f->step;
        set_params(f, xp, &f->sets[1 + j]);
    }
    // Evaluate sets first..np (set 0 kept when it is current).
    size_t off;
    for (int s = first; s <= f->np; s++) {
        off = (size_t)s * f->ntot;
        for (int i = 0; i < f->nidx; i++) {
            f->jobs[(s - first) * f->nidx + i] = (dz_job){.p = &f->sets[s], .trial = f->idx[i], .res = f->fd + off};
            off += 2 * f->c->tr[f->idx[i]].n;
        }
    }
    dz_run_jobs(f->c, f->jobs, (f->np + 1 - first) * f->nidx);
    for (int j = 0; j < f->np; j++) {
        const double *r1 = f->fd + (size_t)(1 + j) * f->ntot;
        for (size_t k = 0; k < f->ntot; k++) gsl_matrix_set(J, k, (size_t)j, (r1[k] - f->fd[k]) / f->step);
    }
    return GSL_SUCCESS;
}

int dz_fit(dz_campaign *c, const int *idx, int nidx, dz_params *p, int np, const dz_pdesc *d, int max_iter,
           dz_fit_result *r)
{
    memset(r, 0, sizeof *r);
    r->np = np;
    fitctx f = {.c = c, .idx = idx, .nidx = nidx, .base = *p, .np = np, .d = d, .step = 1e-2};
    for (int i = 0; i < nidx; i++) f.ntot += 2 * c->tr[idx[i]].n;
    if (np < 1 || np > DZ_MAXP || nidx < 1) return tb_fail(TB_ERR_USAGE, "discover: fit of %d parameters on %d trials", np, nidx);
    if (f.ntot <= (size_t)(np + 3 * nidx)) return tb_fail(TB_ERR_INPUT, "discover: too few samples (%zu) for %d parameters", f.ntot, np);
    int st = TB_OK;
    f.sets = calloc((size_t)np + 1, sizeof *f.sets);
    f.jobs = calloc(((size_t)np + 1) * (size_t)nidx, sizeof *f.jobs);
    f.fd = malloc(((size_t)np + 1) * f.ntot * sizeof *f.fd);
    gsl_multifit_nlinear_workspace *w = NULL;
    gsl_matrix *cov = gsl_matrix_alloc((size_t)np, (size_t)np);
    gsl_matrix *JtJ = gsl_matrix_alloc((size_t)np, (size_t)np);
    gsl_vector *x0 = gsl_vector_alloc((size_t)np);
    if (!f.sets || !f.jobs || !f.fd || !cov || !JtJ || !x0) {
        st = tb_fail(TB_ERR_NOMEM, "discover: out of memory for a fit of %zu residuals", f.ntot);
        goto done;
    }
    for (int i = 0; i < np; i++) gsl_vector_set(x0, (size_t)i, *slot(p, &d[i]) / d[i].scale);
    gsl_multifit_nlinear_fdf fdf = {.f = gsl_f, .df = gsl_df, .fvv = NULL, .n = f.ntot, .p = (size_t)np, .params = &f};
    gsl_multifit_nlinear_parameters prm = gsl_multifit_nlinear_default_parameters();
    prm.trs = gsl_multifit_nlinear_trs_lm;
    prm.scale = gsl_multifit_nlinear_scale_more;
    prm.solver = gsl_multifit_nlinear_solver_qr;
    w = gsl_multifit_nlinear_alloc(gsl_multifit_nlinear_trust, &prm, f.ntot, (size_t)np);
    if (!w) {
        st = tb_fail(TB_ERR_NOMEM, "discover: out of memory for the least-squares workspace");
        goto done;
    }
    gsl_multifit_nlinear_init(x0, &fdf, w);
    int info = 0;
    int gs = gsl_multifit_nlinear_driver((size_t)(max_iter > 0 ? max_iter : 1), 1e-4, 1e-6, 1e-7, NULL, NULL, &info, w);
    r->converged = gs == GSL_SUCCESS;
    r->iterations = (int)gsl_multifit_nlinear_niter(w);
    const gsl_vector *xs = gsl_multifit_nlinear_position(w);
    double xx[DZ_MAXP] = {0};
    for (int i = 0; i < np; i++) xx[i] = gsl_vector_get(xs, (size_t)i);
    set_params(&f, xx, p);
    // Residuals at the solution, their autocorrelation and the covariance.
    const gsl_vector *fv = gsl_multifit_nlinear_residual(w);
    double s0 = 0, s1 = 0, rss = 0;
    {
        size_t off = 0;
        for (int i = 0; i < nidx; i++) {
            size_t n = c->tr[idx[i]].n;
            acf_accumulate(fv->data + off, n, &s0, &s1);
            off += 2 * n;
        }
        for (size_t k = 0; k < f.ntot; k++) rss += fv->data[k] * fv->data[k];
    }
    r->rss = rss;
    r->nobs = f.ntot;
    r->rho1 = s0 > 0 ? s1 / s0 : 0;
    r->n_eff = dz_n_eff(f.ntot, r->rho1, np + 3 * nidx);
    const gsl_matrix *J = gsl_multifit_nlinear_jac(w);
    gsl_blas_dgemm(CblasTrans, CblasNoTrans, 1.0, J, J, 0.0, JtJ);
    gsl_multifit_nlinear_covar(J, 1e-12, cov);
    double dof = (double)f.ntot - np - 3.0 * nidx;
    double s2 = rss / dof * ((double)f.ntot / r->n_eff);
    r->s2 = s2;
    for (int i = 0; i < np; i++)
        for (int k = 0; k < np; k++) r->jtj[i * np + k] = gsl_matrix_get(JtJ, (size_t)i, (size_t)k);
    for (int i = 0; i < np; i++) {
        r->value[i] = natural(&d[i], xx[i]);
        double ci = gsl_matrix_get(cov, (size_t)i, (size_t)i);
        r->se[i] = sqrt(s2 * ci) * d[i].scale;
        r->vif[i] = ci * gsl_matrix_get(JtJ, (size_t)i, (size_t)i);
        if (!(ci > 0) || !isfinite(ci)) r->se[i] = r->vif[i] = INFINITY;
    }
    r->status = gs;
done:
    if (w) gsl_multifit_nlinear_free(w);
    if (cov) gsl_matrix_free(cov);
    if (JtJ) gsl_matrix_free(JtJ);
    if (x0) gsl_vector_free(x0);
    free(f.sets);
    free(f.jobs);
    free(f.fd);
    return st;
}
