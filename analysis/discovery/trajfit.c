// Whole-trajectory model fits for discovery.
//
// A trial is simulated from rest (or its measured initial body velocities)
// at the origin with heading 0, in water-relative coordinates; with a current
// c the pool-frame track is P0 + R(theta) w(tau) + c tau, where tau = scale t
// is true time since t_start. The pose (P0, theta) is eliminated in closed
// form (2-D Procrustes), so the fit is over the model parameters only
// (variable projection). The Jacobian comes from CVODES forward
// sensitivities, one solve per trial (jacobian_sens), or, for the base
// model's fits and with --jacobian fd, from forward differences over whole
// simulations, with steps far above the integrator's error.
#include "trajfit.h"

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

#define DZ_PENALTY 1.0 // m, residual of a failed simulation

// Per-thread buffers, sized for the largest trial.
typedef struct work {
    double *ts, *ys;
} work;

tb_robot dz_robot_with(const tb_robot *robot, const dz_params *p)
{
    tb_robot rb = *robot;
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
    return rb;
}

static void model_for(const dz_campaign *c, const dz_params *p, const dz_trial *t, double phase_rad, tb_model *m,
                      tb_status *st)
{
    tb_robot rb = dz_robot_with(&c->robot, p);
    tb_model_opts o = tb_model_opts_default();
    o.fx = p->fx;
    // The servo lag in closed form: a window of a robot already swimming
    // shows the tail on its periodic response; from rest the servo starts
    // where it stands, at the command's start, and its transient is exact too.
    o.servo_periodic = true;
    o.servo_from_rest = t->start == 'r';
    // The track is simulated in the water's frame; the current's drift is
    // added in the pool frame after the alignment (see run_one).
    o.fx.current_vx_mps = o.fx.current_vy_mps = 0;
    tb_pattern pat = t->pat;
    pat.phase_rad = phase_rad;
    *st = tb_model_init(m, &rb, &pat, &o);
}

// The model's initial body velocities (water-relative, per true second).
// Measured ones (with a measured heading) are over ground per recorded
// second, as the file's columns: the model's state is water-relative, so the
// current, in body axes at the measured heading at t_start (its local fit,
// not one noisy sample), is taken off, and the timebase divided out.
static void initial_state(const dz_trial *t, const double *uvr, double scale, double cx, double cy, double *y0)
{
    if (t->start != 'm' || !t->psi) {
        memcpy(y0 + 3, uvr, 3 * sizeof(double));
        return;
    }
    const double psi0 = t->meas0_se[3] > 0 ? t->meas0[3] : t->psi[0];
    double c0 = cos(psi0), s0 = sin(psi0);
    y0[3] = uvr[0] / scale - (c0 * cx + s0 * cy);
    y0[4] = uvr[1] / scale - (-s0 * cx + c0 * cy);
    y0[5] = uvr[2] / scale;
}

tb_status dz_trial_model(const dz_campaign *c, const dz_params *p, int trial, tb_model *m, double *y0)
{
    const dz_trial *t = &c->tr[trial];
    const dz_nuis *nu = p->nu ? &p->nu[trial] : NULL;
    tb_status st;
    model_for(c, p, t, nu ? nu->v[DZ_NU_PHASE] : t->pat.phase_rad, m, &st);
    if (st) return st;
    memset(y0, 0, TB_NSTATE_MAX * sizeof *y0);
    initial_state(t, nu ? nu->v + DZ_NU_U : t->uvr0, p->fx.timebase_scale, p->fx.current_vx_mps, p->fx.current_vy_mps, y0);
    return TB_OK;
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

// The model's position over the ground of a water-frame point (X, Y) at
// time tk under the alignment (cos and sin of its rotation, translation
// (px, py)) and a current (cx, cy).
static void aligned_at(double ct, double sn, double px, double py, double cx, double cy, double X, double Y, double tk,
                       double *mx, double *my)
{
    *mx = px + ct * X - sn * Y + cx * tk;
    *my = py + sn * X + ct * Y + cy * tk;
}

// The residuals meas - model (x, y interleaved) of a water-frame track X, Y
// (stride apart) at the times ts, aligned with a current (cx, cy).
static void aligned_residuals(const dz_trial *t, const double *ts, double cx, double cy, const double *X, const double *Y,
                              size_t stride, double *res)
{
    double th, px, py, mx, my;
    dz_rigid_align(t, ts, cx, cy, X, Y, stride, &th, &px, &py);
    const double ct = cos(th), sn = sin(th);
    for (size_t k = 0; k < t->n; k++) {
        aligned_at(ct, sn, px, py, cx, cy, X[k * stride], Y[k * stride], ts[k], &mx, &my);
        res[2 * k] = t->x[k] - mx;
        res[2 * k + 1] = t->y[k] - my;
    }
}

// A Jacobian job: the trial's model at x and at x +- h for each column,
// their initial states, times and currents; one sensitivity solve gives
// d(X, Y)/dx at the samples, and each column of the residuals' Jacobian is
// a central difference of the (algebraic) alignment along it. A column
// that moves the timebase moves the sample times too: dX/dx + Xdot dts/dx.
static void run_one_sens(dz_campaign *c, dz_job *j, work *w)
{
    const dz_trial *t = &c->tr[j->trial];
    const int nc = j->ncol;
    const size_t n = t->n;
    const double h = j->h;
    tb_model m, *mp = malloc(2 * (size_t)nc * sizeof *mp), *mm = mp ? mp + nc : NULL;
    tb_sens_param *par = calloc((size_t)nc, sizeof *par);
    double y0[TB_NSTATE_MAX], *yS0 = calloc((size_t)nc * TB_NSTATE_MAX, sizeof *yS0);
    double *dts = calloc((size_t)nc * 3, sizeof *dts), *dcx = dts ? dts + nc : NULL, *dcy = dts ? dts + 2 * nc : NULL;
    double *dys = malloc(n * (size_t)nc * TB_NSTATE_MAX * sizeof *dys);
    double *buf = malloc(n * 8 * sizeof *buf); // X+, Y+, X-, Y-, ts+, ts-, dX/dt, dY/dt (n each), reused per column
    double *rp = malloc(4 * n * sizeof *rp), *rm = rp ? rp + 2 * n : NULL;
    tb_integrator *it = NULL;
    tb_status st = mp && par && yS0 && dts && dys && buf && rp ? TB_OK : tb_fail(TB_ERR_NOMEM, "discover: out of memory for a Jacobian");
    if (st == TB_OK) st = dz_trial_model(c, j->p, j->trial, &m, y0);
    const int ns = m.nstate;
    const double scale = j->p->fx.timebase_scale, cx = j->p->fx.current_vx_mps, cy = j->p->fx.current_vy_mps;
    for (int k = 0; k < nc && st == TB_OK; k++) {
        double yp[TB_NSTATE_MAX], ym[TB_NSTATE_MAX];
        if ((st = dz_trial_model(c, j->colp[k], j->trial, &mp[k], yp)) || (st = dz_trial_model(c, j->colm[k], j->trial, &mm[k], ym)))
            break;
        if (mp[k].nstate != ns || mm[k].nstate != ns) {
            st = tb_fail(TB_ERR_SOLVER, "discover: a Jacobian column changes the model's states");
            break;
        }
        for (int i = 0; i < ns; i++) yS0[(size_t)k * ns + i] = (yp[i] - ym[i]) / (2 * h);
        dts[k] = (j->colp[k]->fx.timebase_scale - j->colm[k]->fx.timebase_scale) / (2 * h);
        dcx[k] = (j->colp[k]->fx.current_vx_mps - j->colm[k]->fx.current_vx_mps) / (2 * h);
        dcy[k] = (j->colp[k]->fx.current_vy_mps - j->colm[k]->fx.current_vy_mps) / (2 * h);
        par[k] = (tb_sens_param){.kind = TB_SENS_MODEL, .scale = 1, .model_plus = &mp[k], .model_minus = &mm[k], .h = h};
    }
    if (st == TB_OK) st = tb_integrator_create(&m, c->rtol, c->rtol * 1e-3, &it);
    if (st == TB_OK) {
        tb_integrator_set_sens_errcon(it, false); // the Jacobian needs no error control of its own (1e-5 off: the test)
        for (size_t k = 0; k < n; k++) w->ts[k] = scale * t->t[k];
        st = tb_integrator_run_sens0(it, 0, y0, yS0, (int)n, w->ts, w->ys, nc, par, dys);
    }
    tb_integrator_destroy(it);
    j->st = st;
    if (st == TB_OK) {
        aligned_residuals(t, w->ts, cx, cy, w->ys, w->ys + 1, (size_t)ns, j->res);
        double ss = 0;
        for (size_t k = 0; k < 2 * n; k++) ss += j->res[k] * j->res[k];
        j->ss = ss;
        double *Xp = buf, *Yp = buf + n, *Xm = buf + 2 * n, *Ym = buf + 3 * n, *tp = buf + 4 * n, *tm = buf + 5 * n;
        double *vx = buf + 6 * n, *vy = buf + 7 * n; // model velocity dX/dt, dY/dt at the samples (timebase columns)
        bool have_v = false;
        for (int cI = 0; cI < nc && st == TB_OK; cI++) {
            if (dts[cI] != 0 && !have_v) {
                for (size_t k = 0; k < n && st == TB_OK; k++) {
                    double f[TB_NSTATE_MAX];
                    if (tb_model_rhs(&m, w->ts[k], w->ys + k * ns, f, NULL)) st = tb_fail(TB_ERR_SOLVER, "discover: model failed");
                    vx[k] = f[0];
                    vy[k] = f[1];
                }
                have_v = true;
            }
            for (size_t k = 0; k < n; k++) {
                const double *d = dys + (k * (size_t)nc + (size_t)cI) * ns;
                double dX = d[0] + (dts[cI] != 0 ? vx[k] * dts[cI] * t->t[k] : 0);
                double dY = d[1] + (dts[cI] != 0 ? vy[k] * dts[cI] * t->t[k] : 0);
                Xp[k] = w->ys[k * ns] + h * dX;
                Yp[k] = w->ys[k * ns + 1] + h * dY;
                Xm[k] = w->ys[k * ns] - h * dX;
                Ym[k] = w->ys[k * ns + 1] - h * dY;
                tp[k] = w->ts[k] + h * dts[cI] * t->t[k];
                tm[k] = w->ts[k] - h * dts[cI] * t->t[k];
            }
            aligned_residuals(t, tp, cx + h * dcx[cI], cy + h * dcy[cI], Xp, Yp, 1, rp);
            aligned_residuals(t, tm, cx - h * dcx[cI], cy - h * dcy[cI], Xm, Ym, 1, rm);
            for (size_t k = 0; k < 2 * n; k++) j->jac[k * (size_t)nc + (size_t)cI] = (rp[k] - rm[k]) / (2 * h);
        }
        j->st = st;
    }
    free(mp);
    free(par);
    free(yS0);
    free(dts);
    free(dys);
    free(buf);
    free(rp);
}

static void run_one(dz_campaign *c, dz_job *j, work *w)
{
    if (j->jac) {
        run_one_sens(c, j, w);
        return;
    }
    const dz_trial *t = &c->tr[j->trial];
    tb_model m;
    double y0[TB_NSTATE_MAX];
    tb_status st = dz_trial_model(c, j->p, j->trial, &m, y0);
    tb_integrator *it = NULL;
    if (st == TB_OK) st = tb_integrator_create(&m, c->rtol, c->rtol * 1e-3, &it);
    const double scale = j->p->fx.timebase_scale;
    const double cx = j->p->fx.current_vx_mps, cy = j->p->fx.current_vy_mps;
    const int ns = m.nstate;
    if (st == TB_OK) {
        for (size_t k = 0; k < t->n; k++) w->ts[k] = scale * t->t[k];
        double y1[TB_NSTATE_MAX];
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
        double mx, my;
        aligned_at(ct, st_, px, py, cx, cy, w->ys[k * ns], w->ys[k * ns + 1], w->ts[k], &mx, &my);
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

// The jobs of one dz_run_jobs, in dispatch order, and each thread's buffers.
typedef struct pool {
    dz_campaign *c;
    dz_job *jobs;
    const int *order;  // dispatch order (longest trials first), NULL: as listed
    work w[TB_PARALLEL_MAX];
} pool;

static void pool_job(void *ctx, int wi, int k)
{
    pool *pl = ctx;
    if (pl->order) k = pl->order[k];
    work *w = &pl->w[wi];
    if (!w->ts || !w->ys) {
        pl->jobs[k].st = tb_fail(TB_ERR_NOMEM, "discover: out of memory");
        penalise(&pl->jobs[k], &pl->c->tr[pl->jobs[k].trial]);
        return;
    }
    run_one(pl->c, &pl->jobs[k], w);
}

// Longest trial first (then as listed): the last jobs to start are short,
// so that no thread is left running a long trial while the others wait.
typedef struct job_len {
    size_t n;
    int job;
} job_len;

static int cmp_longest(const void *a, const void *b)
{
    const job_len *x = a, *y = b;
    return x->n != y->n ? (x->n < y->n ? 1 : -1) : (x->job > y->job) - (x->job < y->job);
}

void dz_run_jobs(dz_campaign *c, dz_job *jobs, int njobs)
{
    pool pl = {.c = c, .jobs = jobs};
    const int nt = tb_parallel_threads(c->threads, njobs);
    job_len *jl = nt > 1 ? malloc((size_t)njobs * sizeof *jl) : NULL;
    int *order = jl ? malloc((size_t)njobs * sizeof *order) : NULL;
    if (order) { // each job's result is its own: the order changes no number
        for (int k = 0; k < njobs; k++) jl[k] = (job_len){c->tr[jobs[k].trial].n, k};
        qsort(jl, (size_t)njobs, sizeof *jl, cmp_longest);
        for (int k = 0; k < njobs; k++) order[k] = jl[k].job;
        pl.order = order;
    }
    for (int i = 0; i < nt; i++) {
        pl.w[i].ts = malloc(c->nmax * sizeof *pl.w[i].ts);
        pl.w[i].ys = malloc(c->nmax * TB_NSTATE_MAX * sizeof *pl.w[i].ys);
    }
    tb_parallel_for(njobs, nt, pool_job, &pl);
    for (int i = 0; i < nt; i++) {
        free(pl.w[i].ts);
        free(pl.w[i].ys);
    }
    free(order);
    free(jl);
    c->nsim += njobs;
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
        // A simulation the integrator gave up on has scored the penalty: the
        // parameters predict that trial badly, which is a score, not an error.
        if (jobs[i].st && jobs[i].st != TB_ERR_SOLVER && !st) st = jobs[i].st;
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

// Scale of a nuisance in the fit (x = value / scale), so that the
// forward-difference step (0.01 in x) is 0.6 deg, 0.1 mm/s or 0.06 deg/s.
static const double NU_SCALE[DZ_NNU] = {1.0, 0.01, 0.01, 0.1};
// Initial velocities are held within ten times anything the robot does
// (m/s, m/s, rad/s): a step far outside makes the integrator stall.
static const double NU_MAX[DZ_NNU] = {INFINITY, 0.3, 0.3, 5.0};

static double nu_value(int kind, double x)
{
    double v = x * NU_SCALE[kind];
    return v > NU_MAX[kind] ? NU_MAX[kind] : v < -NU_MAX[kind] ? -NU_MAX[kind] : v;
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

// Parameter set s at x: globals into sets[s], nuisances into its own array.
static void set_params(fitctx *f, const double *x, int s)
{
    dz_params *p = &f->sets[s];
    *p = f->base;
    for (int i = 0; i < f->np; i++) *slot(p, &f->d[i]) = natural(&f->d[i], x[i]);
    if (!f->base.nu) return;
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
    for (int i = 0; i < f->np; i++) gsl_vector_set(x, (size_t)i, *(const double *)((const char *)p + f->d[i].off) / f->d[i].scale);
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
static double prior_scale(const dz_campaign *c) { return c->prior_scale > 1 ? c->prior_scale : 1; }

static double prior_weight(const fitctx *f, int m)
{
    const dz_trial *t = &f->c->tr[f->nu_trial[m]];
    return t->noise_m / (t->meas0_se[nu_prior_slot(f, m)] * prior_scale(f->c));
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

// Their Jacobian: each row moves with its own nuisance only (linear, except
// where nu_value clamps).
static void prior_jacobian(const fitctx *f, const double *x, gsl_matrix *J)
{
    for (int i = 0; i < f->nprior; i++) {
        int m = f->pr_nu[i], q = f->nu_kind[m];
        double v = x[f->np + m] * NU_SCALE[q];
        double d = fabs(v) < NU_MAX[q] ? NU_SCALE[q] * prior_weight(f, m) : 0;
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
    acf_accumulate(res, n, &s0, &s1);
    for (size_t i = 0; i < 2 * n; i++) ss += res[i] * res[i];
    const double n2 = (double)(2 * n), dof = n2 - k - 3;
    if (!(dof > 0) || !(ss > 0)) return s2;
    const double ne = dz_n_eff(2 * n, s0 > 0 ? s1 / s0 : 0, k + 3);
    const double own = ss / dof * (ne > 0 ? n2 / ne : 1);
    return own > s2 ? own : s2;
}

static void fit_stats(fitctx *f, gsl_multifit_nlinear_workspace *w, gsl_matrix *cov, gsl_matrix *JtJ, dz_params *p,
                      dz_fit_result *r)
{
    const int nx = f->np + f->nnu;
    const gsl_vector *fv = gsl_multifit_nlinear_residual(w);
    double s0 = 0, s1 = 0, rss = 0;
    size_t off = 0;
    for (int i = 0; i < f->nidx; i++) {
        size_t n = f->c->tr[f->idx[i]].n;
        acf_accumulate(fv->data + off, n, &s0, &s1);
        off += 2 * n;
    }
    // The RSS, nobs and the variance behind the SEs are the positions' alone:
    // the prior rows shape J (their information enters the covariance) but
    // are not observations of the model. So the RSS stays comparable with
    // dz_score's (held-out errors, the unknown-robot start), and the nested
    // tests, which still count every nuisance in k, stay valid: a prior only
    // shrinks its nuisance, which uses less than the one degree of freedom
    // charged for it (conservative).
    for (size_t k = 0; k < f->ntot; k++) rss += fv->data[k] * fv->data[k];
    for (int i = 0; i < f->nprior; i++) { // (value - measured) / sigma, sigma the measurement's own SE
        double z = fv->data[f->ntot + (size_t)i] / f->c->tr[f->nu_trial[f->pr_nu[i]]].noise_m * prior_scale(f->c);
        r->prior_chi2 += z * z;
    }
    r->rss = rss;
    r->nobs = f->ntot;
    r->rho1 = s0 > 0 ? s1 / s0 : 0;
    r->n_eff = dz_n_eff(f->ntot, r->rho1, nx + 3 * f->nidx);
    // J^T J and the covariance from J's non-zeros (the nuisance columns are
    // block-sparse): as gsl_multifit_nlinear_covar, without a QR of all of J.
    if (dz_lsq_covar(gsl_multifit_nlinear_jac(w), &f->lay, 1e-12, JtJ, cov) != GSL_SUCCESS) {
        gsl_matrix_set_all(cov, NAN);
        gsl_matrix_set_zero(JtJ);
    }
    double dof = (double)f->ntot - nx - 3.0 * f->nidx;
    double s2 = rss / dof * ((double)f->ntot / r->n_eff);
    r->s2 = s2;
    global_fisher(cov, JtJ, f->np, r->jtj);
    for (int i = 0; i < nx; i++) {
        double ci = gsl_matrix_get(cov, (size_t)i, (size_t)i);
        double se = ci > 0 && isfinite(ci) ? sqrt(s2 * ci) : INFINITY;
        if (i < f->np) {
            r->value[i] = natural(&f->d[i], f->xx[i]);
            r->se[i] = se * f->d[i].scale;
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

// The driver's callback after each iteration: with rss_only, the next is
// the last, whose Jacobian would serve only the SEs. (In the stability
// folds of the 72 real Tan-lab trials, 2-iteration refits, that Jacobian
// was a third of the sensitivity solves.)
static void before_last(const size_t iter, void *params, const gsl_multifit_nlinear_workspace *w)
{
    (void)w;
    fitctx *f = params;
    if ((int)iter + 1 >= f->max_iter) f->skip_jac = true;
}

static int fit_once(dz_campaign *c, const int *idx, int nidx, dz_params *p, int np, const dz_pdesc *d, int max_iter,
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
    prm.trs = gsl_multifit_nlinear_trs_lm;
    prm.scale = gsl_multifit_nlinear_scale_more;
    prm.solver = dz_lsq_block_solver; // the QR solver's steps, using the block-sparse nuisances
    w = gsl_multifit_nlinear_alloc(gsl_multifit_nlinear_trust, &prm, f.ntot + (size_t)f.nprior, nx);
    if (!w) {
        st = tb_fail(TB_ERR_NOMEM, "discover: out of memory for the least-squares workspace");
        goto done;
    }
    gsl_multifit_nlinear_init(x0, &fdf, w);
    int info = 0;
    f.max_iter = max_iter > 0 ? max_iter : 1;
    f.skip_jac = c->rss_only && f.max_iter == 1;
    int gs = gsl_multifit_nlinear_driver((size_t)f.max_iter, 1e-4, 1e-6, 1e-7, c->rss_only ? before_last : NULL, &f, &info, w);
    r->converged = gs == GSL_SUCCESS;
    r->iterations = (int)gsl_multifit_nlinear_niter(w);
    get_x(&f, gsl_multifit_nlinear_position(w), f.xx);
    fit_stats(&f, w, cov, JtJ, p, r);
    store_solution(&f, p);
    r->status = gs;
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
// instantaneous state at all (the real robot's surge and yaw oscillate within
// a beat more than the model's: on 18 Tan-lab trials chi^2 / n is 190, and
// held to their SEs the fits went to a worse optimum, 4.4 -> 8.6 mm
// held-out). Every prior of the campaign is then widened by the Birge ratio
// sqrt(chi^2 / n), once (there: 4.4 mm again). A model that only lacks an
// effect misses them by less (a base model bent to mimic a current: chi^2 / n
// 2-13), and keeps them at their SEs: they are what reveals the current.
static bool widen_priors(dz_campaign *c, const dz_fit_result *r)
{
    if (r->n_prior == 0 || c->prior_scale > 1) return false;
    const double b = r->prior_chi2 / r->n_prior;
    if (!(b > PRIOR_GROSS)) return false;
    c->prior_scale = sqrt(b);
    return true;
}

// --- the nuisances alone: one fit per trial ------------------------------------------
//
// With the model held fixed (np 0) the fit is separable: a trial's
// nuisances move only its own residuals. So each trial is fitted on its own,
// the trials spread over the campaign's threads (each fit then runs its
// simulations on its worker's thread). The optimum is the joint fit's, but
// each trial has its own trust region: jointly, one damping parameter served
// every trial, and on the real Tan-lab trials 15 iterations left the
// held-out trials' nuisances short of their optimum, the cost still falling
// by up to 1 % per iteration, so that a held-out error carried an error of
// its own near the 1 % gain that names an effect.

typedef struct sep_fit {
    dz_campaign *c;
    const int *idx, *order;
    const dz_params *p;
    int max_iter;
    dz_campaign cw[TB_PARALLEL_MAX]; // each worker's view of the campaign (one thread, its own count)
    dz_fit_result *fr;
    int *st, *fitted;
    char err[TB_PARALLEL_MAX][256];
} sep_fit;

static void sep_job(void *arg, int w, int k)
{
    sep_fit *s = arg;
    const int i = s->order[k], tr = s->idx[i];
    dz_params q = *s->p; // its nu and nu_se are the caller's: each trial writes its own entries
    const int nnu = dz_count_nuis(s->c, &tr, 1, &q);
    s->fitted[i] = nnu > 0 && 2 * s->c->tr[tr].n > (size_t)(nnu + 3);
    if (s->fitted[i]) {
        s->st[i] = fit_once(&s->cw[w], &tr, 1, &q, 0, NULL, s->max_iter, &s->fr[i]);
    } else { // nothing to fit (or too few samples for its nuisances): scored as it is
        memset(&s->fr[i], 0, sizeof s->fr[i]);
        s->fr[i].nobs = 2 * s->c->tr[tr].n;
        s->fr[i].converged = true;
        size_t ns;
        s->st[i] = dz_score(&s->cw[w], &tr, 1, &q, &s->fr[i].rss, &ns, &s->fr[i].rho1);
    }
    if (s->st[i]) snprintf(s->err[w], sizeof s->err[w], "%s", tb_last_error());
}

static int fit_separate(dz_campaign *c, const int *idx, int nidx, dz_params *p, int max_iter, dz_fit_result *r)
{
    memset(r, 0, sizeof *r);
    sep_fit s = {.c = c, .idx = idx, .p = p, .max_iter = max_iter};
    const int nt = tb_parallel_threads(c->threads, nidx);
    job_len *jl = malloc((size_t)nidx * sizeof *jl);
    int *order = malloc((size_t)nidx * sizeof *order);
    s.fr = malloc((size_t)nidx * sizeof *s.fr);
    s.st = calloc((size_t)nidx, sizeof *s.st);
    s.fitted = calloc((size_t)nidx, sizeof *s.fitted);
    int st = TB_OK;
    if (!jl || !order || !s.fr || !s.st || !s.fitted) {
        st = tb_fail(TB_ERR_NOMEM, "discover: out of memory for a fit of %d trials' nuisances", nidx);
        goto done;
    }
    for (int i = 0; i < nidx; i++) jl[i] = (job_len){c->tr[idx[i]].n, i};
    qsort(jl, (size_t)nidx, sizeof *jl, cmp_longest);
    for (int i = 0; i < nidx; i++) order[i] = jl[i].job;
    s.order = order;
    for (int w = 0; w < nt; w++) {
        s.cw[w] = *c;
        s.cw[w].threads = 1;
        s.cw[w].nsim = 0;
    }
    tb_parallel_for(nidx, nt, sep_job, &s);
    for (int w = 0; w < nt; w++) c->nsim += s.cw[w].nsim;
    // The joint fit's statistics from the trials'. A trial's residuals are
    // its own, so the pooled lag-1 sum is each trial's rho1 times its RSS.
    double s1 = 0;
    r->converged = true;
    r->status = GSL_SUCCESS;
    for (int i = 0; i < nidx && st == TB_OK; i++) {
        if (s.st[i]) { // (the message was the worker's own)
            const char *why = "discover: the nuisances of a trial could not be fitted";
            for (int w = 0; w < nt; w++)
                if (s.err[w][0]) { why = s.err[w]; break; }
            st = tb_fail(s.st[i], "%s", why);
            break;
        }
        const dz_fit_result *f = &s.fr[i];
        r->n_nuis += f->n_nuis;
        r->n_prior += f->n_prior;
        r->prior_chi2 += f->prior_chi2;
        r->rss += f->rss;
        r->nobs += f->nobs;
        s1 += f->rho1 * f->rss;
        if (f->iterations > r->iterations) r->iterations = f->iterations;
        if (s.fitted[i] && !f->converged) {
            r->converged = false;
            r->status = f->status;
        }
    }
    if (st) goto done;
    r->rho1 = r->rss > 0 ? s1 / r->rss : 0;
    r->n_eff = dz_n_eff(r->nobs, r->rho1, r->n_nuis + 3 * nidx);
    const double dof = (double)r->nobs - r->n_nuis - 3.0 * nidx;
    r->s2 = dof > 0 ? r->rss / dof * ((double)r->nobs / r->n_eff) : NAN;
    // The joint fit's SEs of a trial's nuisances use the larger of the
    // trial's residual variance and the campaign's (nuisance_s2): the
    // campaign's is the floor here too.
    if (p->nu_se && r->s2 > 0)
        for (int i = 0; i < nidx; i++) {
            const dz_fit_result *f = &s.fr[i];
            if (!s.fitted[i] || !(f->s2 > 0) || f->s2 >= r->s2) continue;
            const double k = sqrt(r->s2 / f->s2);
            for (int q = 0; q < DZ_NNU; q++)
                if (c->tr[idx[i]].fit_nu & 1u << q) p->nu_se[idx[i]].v[q] *= k;
        }
done:
    free(jl);
    free(order);
    free(s.fr);
    free(s.st);
    free(s.fitted);
    return st;
}

int dz_fit(dz_campaign *c, const int *idx, int nidx, dz_params *p, int np, const dz_pdesc *d, int max_iter,
           dz_fit_result *r)
{
    // The starting point, to redo the fit from it if the priors are widened.
    const dz_params p0 = *p;
    dz_nuis *nu0 = p->nu && !(c->prior_scale > 1) ? malloc((size_t)c->n * sizeof *nu0) : NULL;
    if (nu0) memcpy(nu0, p->nu, (size_t)c->n * sizeof *nu0);
    const bool separate = np == 0 && nidx > 1 && p->nu;
    int st = separate ? fit_separate(c, idx, nidx, p, max_iter, r) : fit_once(c, idx, nidx, p, np, d, max_iter, r);
    if (st == TB_OK && nu0 && widen_priors(c, r)) {
        *p = p0;
        memcpy(p->nu, nu0, (size_t)c->n * sizeof *nu0);
        st = separate ? fit_separate(c, idx, nidx, p, max_iter, r) : fit_once(c, idx, nidx, p, np, d, max_iter, r);
    }
    free(nu0);
    return st;
}

bool dz_priors_agree(const dz_campaign *c, const dz_fit_result *r)
{
    const double n = r->n_prior, w = prior_scale(c);
    return n == 0 || r->prior_chi2 / (w * w) <= n + 3 * sqrt(2 * n);
}

// Squared prior rows of trial t's nuisances nu (the fit's objective beside
// the positions; 0 without a measured start).
static double prior_ss(const dz_campaign *c, const dz_trial *t, const dz_nuis *nu)
{
    double ss = 0;
    for (int q = DZ_NU_U; q <= DZ_NU_R; q++) {
        const int k = q - DZ_NU_U;
        if (t->start != 'm' || !(t->fit_nu & 1u << q) || !(t->meas0_se[k] > 0) || !(t->noise_m > 0)) continue;
        ss += pow((nu->v[q] - t->meas0[k]) * t->noise_m / (t->meas0_se[k] * prior_scale(c)), 2);
    }
    return ss;
}

// Circular distance of two phases (rad).
static double phase_dist(double a, double b)
{
    double d = fmod(fabs(a - b), 2 * M_PI);
    return d > M_PI ? 2 * M_PI - d : d;
}

#define SCAN_REFINE_ITER 4     // LM iterations of the nuisances from each of them
#define SCAN_MODE_RAD (M_PI / 4) // refined phases farther apart than this are distinct modes

// Scratch of one phase scan.
typedef struct scan {
    int *ph;                   // trials of idx that fit their phase
    int nph, nstart, nrefine;
    double *raw;               // nstart x nph: misfit of each start with the other nuisances as they are
    int *rank;                 // nrefine x nph: the best raw starts of each trial
    dz_nuis *best;             // per trial (indexed by trial): the best refined nuisances
    double *ss1, *ss2;         // per ph entry: objective of the best, and of the best distinct mode
    dz_nuis *nu;               // nstart x c->n nuisances, one set per start
    dz_params *ps;             // nstart parameter sets
    dz_job *jobs;              // nstart x nph
} scan;

static void scan_free(scan *sc)
{
    free(sc->ph);
    free(sc->raw);
    free(sc->rank);
    free(sc->best);
    free(sc->ss1);
    free(sc->ss2);
    free(sc->nu);
    free(sc->ps);
    free(sc->jobs);
}

// The phase of start s for trial tr: offsets from p's, so that p's own is among them.
static double start_phase(const dz_params *p, int tr, int s, int nstart)
{
    return fmod(p->nu[tr].v[DZ_NU_PHASE] + 2 * M_PI * s / nstart, 2 * M_PI);
}

// Every start on every scanned trial, the other nuisances as they are; the
// nrefine best starts of each trial into sc->rank.
static void scan_raw(dz_campaign *c, const dz_params *p, scan *sc)
{
    int nj = 0;
    for (int s = 0; s < sc->nstart; s++) {
        sc->ps[s] = *p;
        sc->ps[s].nu = sc->nu + (size_t)s * (size_t)c->n;
        sc->ps[s].nu_se = NULL;
        memcpy(sc->ps[s].nu, p->nu, (size_t)c->n * sizeof *p->nu);
        for (int i = 0; i < sc->nph; i++) {
            const int tr = sc->ph[i];
            sc->ps[s].nu[tr].v[DZ_NU_PHASE] = start_phase(p, tr, s, sc->nstart);
            sc->jobs[nj++] = (dz_job){.p = &sc->ps[s], .trial = tr};
        }
    }
    dz_run_jobs(c, sc->jobs, nj);
    for (int s = 0; s < sc->nstart; s++)
        for (int i = 0; i < sc->nph; i++) sc->raw[s * sc->nph + i] = sc->jobs[s * sc->nph + i].ss;
    for (int i = 0; i < sc->nph; i++)
        for (int k = 0; k < sc->nrefine; k++) { // selection: the k-th smallest
            int b = -1;
            for (int s = 0; s < sc->nstart; s++) {
                bool used = false;
                for (int q = 0; q < k; q++) used |= sc->rank[q * sc->nph + i] == s;
                if (!used && (b < 0 || sc->raw[s * sc->nph + i] < sc->raw[b * sc->nph + i])) b = s;
            }
            sc->rank[k * sc->nph + i] = b;
        }
}

// Refinement k: each trial from its k-th best raw start, its nuisances
// fitted with the model held fixed; the objective of each trial, and the
// bookkeeping of its best and best distinct mode.
static int scan_refine(dz_campaign *c, const dz_params *p, scan *sc, int k)
{
    dz_params q = *p;
    q.nu = sc->nu; // start 0's block is free again after the raw scan
    q.nu_se = NULL;
    memcpy(q.nu, p->nu, (size_t)c->n * sizeof *q.nu);
    for (int i = 0; i < sc->nph; i++)
        q.nu[sc->ph[i]].v[DZ_NU_PHASE] = start_phase(p, sc->ph[i], sc->rank[k * sc->nph + i], sc->nstart);
    dz_fit_result fr;
    int st = dz_fit(c, sc->ph, sc->nph, &q, 0, NULL, SCAN_REFINE_ITER, &fr);
    if (st) return st;
    for (int i = 0; i < sc->nph; i++) sc->jobs[i] = (dz_job){.p = &q, .trial = sc->ph[i]};
    dz_run_jobs(c, sc->jobs, sc->nph);
    for (int i = 0; i < sc->nph; i++) {
        const int tr = sc->ph[i];
        const double ss = sc->jobs[i].ss + prior_ss(c, &c->tr[tr], &q.nu[tr]);
        const double far = k == 0 ? 0 : phase_dist(q.nu[tr].v[DZ_NU_PHASE], sc->best[tr].v[DZ_NU_PHASE]);
        if (k == 0 || ss < sc->ss1[i]) {
            if (k > 0 && far > SCAN_MODE_RAD) sc->ss2[i] = sc->ss1[i]; // the old best is another mode
            sc->ss1[i] = ss;
            sc->best[tr] = q.nu[tr];
        } else if (far > SCAN_MODE_RAD && ss < sc->ss2[i]) {
            sc->ss2[i] = ss;
        }
    }
    return TB_OK;
}

// Without refinement: each trial's best raw start, and the best raw start
// of another mode.
static void scan_keep_raw(dz_campaign *c, const dz_params *p, scan *sc)
{
    for (int i = 0; i < sc->nph; i++) {
        const int tr = sc->ph[i];
        int b = 0;
        for (int s = 1; s < sc->nstart; s++)
            if (sc->raw[s * sc->nph + i] < sc->raw[b * sc->nph + i]) b = s;
        sc->best[tr] = p->nu[tr];
        sc->best[tr].v[DZ_NU_PHASE] = start_phase(p, tr, b, sc->nstart);
        sc->ss1[i] = sc->raw[b * sc->nph + i];
        for (int s = 0; s < sc->nstart; s++)
            if (phase_dist(start_phase(p, tr, s, sc->nstart), sc->best[tr].v[DZ_NU_PHASE]) > SCAN_MODE_RAD &&
                sc->raw[s * sc->nph + i] < sc->ss2[i])
                sc->ss2[i] = sc->raw[s * sc->nph + i];
    }
}

int dz_scan_phases(dz_campaign *c, const int *idx, int nidx, dz_params *p, int nstart, int nrefine)
{
    if (!p->nu || nstart < 1) return TB_OK;
    scan sc = {.nstart = nstart, .nrefine = nrefine < 0 ? 0 : nrefine > nstart ? nstart : nrefine};
    sc.ph = malloc((size_t)nidx * sizeof *sc.ph);
    for (int i = 0; sc.ph && i < nidx; i++)
        if (c->tr[idx[i]].fit_nu & 1u << DZ_NU_PHASE) sc.ph[sc.nph++] = idx[i];
    if (sc.ph && sc.nph == 0) {
        scan_free(&sc);
        return TB_OK;
    }
    const size_t nph = (size_t)sc.nph, ns = (size_t)nstart;
    sc.raw = malloc(ns * nph * sizeof *sc.raw);
    sc.rank = malloc((size_t)(sc.nrefine > 0 ? sc.nrefine : 1) * nph * sizeof *sc.rank);
    sc.best = malloc((size_t)c->n * sizeof *sc.best);
    sc.ss1 = malloc(nph * sizeof *sc.ss1);
    sc.ss2 = malloc(nph * sizeof *sc.ss2);
    sc.nu = malloc(ns * (size_t)c->n * sizeof *sc.nu);
    sc.ps = malloc(ns * sizeof *sc.ps);
    sc.jobs = malloc(ns * nph * sizeof *sc.jobs);
    int st = sc.ph && sc.raw && sc.rank && sc.best && sc.ss1 && sc.ss2 && sc.nu && sc.ps && sc.jobs
                 ? TB_OK
                 : tb_fail(TB_ERR_NOMEM, "discover: out of memory for the phase scan");
    if (st == TB_OK) scan_raw(c, p, &sc);
    for (int i = 0; st == TB_OK && i < sc.nph; i++) sc.ss2[i] = INFINITY;
    for (int k = 0; st == TB_OK && k < sc.nrefine; k++) st = scan_refine(c, p, &sc, k);
    if (st == TB_OK && sc.nrefine == 0) scan_keep_raw(c, p, &sc);
    // Each trial keeps its best refined nuisances, and how well the best
    // other mode fits, as a chi^2 difference against the trial's own
    // residual variance.
    for (int i = 0; st == TB_OK && i < sc.nph; i++) {
        dz_trial *t = &c->tr[sc.ph[i]];
        p->nu[sc.ph[i]] = sc.best[sc.ph[i]];
        const double s2 = sc.ss1[i] / (double)(2 * t->n);
        t->phase_alt_dchi2 = s2 > 0 ? (sc.ss2[i] - sc.ss1[i]) / s2 : INFINITY;
    }
    scan_free(&sc);
    return st;
}
