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
#include "trajfit_int.h"

#include "laws.h"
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

// Where the variant's drag and lift laws read C_D, K_D and C_Lbeta in rb.
static void coef_slots(tb_robot *rb, const tb_model_opts *mo, double **cd, double **kd, double **cl)
{
    const bool adapted = mo->drag == TB_DRAG_ADAPTED;
    if (mo->lift == TB_LIFT_BIAS) {
        *cd = adapted ? &rb->cd0_bias : &rb->cd_bias;
        *kd = adapted ? &rb->kd0_bias_kgm2 : &rb->kd_bias_kgm2;
        *cl = &rb->cl_bias;
    } else {
        *cd = adapted ? &rb->cd0 : &rb->cd;
        *kd = adapted ? &rb->kd0_kgm2 : &rb->kd_kgm2;
        *cl = &rb->cl_beta;
    }
}

void dz_robot_coefs(const tb_robot *rb, const tb_model_opts *mo, double *cd, double *kd, double *cl)
{
    tb_robot r = *rb;
    double *pcd, *pkd, *pcl;
    coef_slots(&r, mo, &pcd, &pkd, &pcl);
    *cd = *pcd;
    *kd = *pkd;
    *cl = *pcl;
}

void dz_robot_set_coefs(tb_robot *rb, const tb_model_opts *mo, double cd, double kd, double cl)
{
    double *pcd, *pkd, *pcl;
    coef_slots(rb, mo, &pcd, &pkd, &pcl);
    *pcd = cd;
    *pkd = kd;
    *pcl = cl;
}

tb_robot dz_robot_with(const tb_robot *robot, const tb_model_opts *mo, const dz_params *p)
{
    tb_robot rb = *robot;
    double *cd, *kd, *cl;
    coef_slots(&rb, mo, &cd, &kd, &cl);
    *cd = p->cd;
    *kd = p->kd;
    *cl = p->cl;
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
    // A coefficient law makes this trial's coefficients its own (laws.h).
    dz_params q;
    if (dz_law_any(p)) {
        q = *p;
        dz_law_apply(p, &t->pat, &q.cd, &q.kd, &q.cl, &q.tail_d);
        // Floored at 0, as the model floors an adapted drag (drag_floor): a
        // law's line below 0 at a pattern of the campaign's is no drag, and
        // the robot would not validate (a discovery stopped there, its
        // whole result lost).
        if (c->model.drag_floor) {
            q.cd = fmax(q.cd, 0.0);
            q.kd = fmax(q.kd, 0.0);
        }
        p = &q;
    }
    tb_robot rb = dz_robot_with(&c->robot, &c->model, p);
    tb_model_opts o = c->model;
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
void dz_initial_state(const dz_trial *t, const double *uvr, double scale, double cx, double cy, double *y0)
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

double dz_trial_phase(const dz_campaign *c, const dz_params *p, int trial)
{
    const dz_trial *t = &c->tr[trial];
    double phase = p->nu ? p->nu[trial].v[DZ_NU_PHASE] : t->pat.phase_rad;
    // A recorded phase (of the command at t_start) advanced to a late
    // window's first sample over its lead in recorded time: the tail ran
    // `scale` times as long in true time (a fitted phase is the window's own).
    if (!(t->fit_nu & 1u << DZ_NU_PHASE) && t->lead_s > 0)
        phase += 2 * M_PI * t->pat.freq_hz * (p->fx.timebase_scale - 1) * t->lead_s;
    return phase;
}

tb_status dz_trial_model(const dz_campaign *c, const dz_params *p, int trial, tb_model *m, double *y0)
{
    const dz_trial *t = &c->tr[trial];
    const dz_nuis *nu = p->nu ? &p->nu[trial] : NULL;
    tb_status st;
    model_for(c, p, t, dz_trial_phase(c, p, trial), m, &st);
    if (st) return st;
    memset(y0, 0, TB_NSTATE_MAX * sizeof *y0);
    dz_initial_state(t, nu ? nu->v + DZ_NU_U : t->uvr0, p->fx.timebase_scale, p->fx.current_vx_mps, p->fx.current_vy_mps, y0);
    return TB_OK;
}

// Internal steps a fit's simulation may take per simulated second. A
// simulation takes 20-200 a second (25-1000 over a real trial's window, at
// most 4000 in a 5 s window, on the 72 real trials and the bench's
// campaigns); one whose parameters make the robot stiff or blow up ran to
// CVODE's cap of 1e5 steps at one output time and failed there, scored the
// penalty: on the 72 real trials 375 simulations of 187 000 took a fifth of
// the CPU that way. The budget fails them sooner, with the same score.
#define DZ_STEP_BUDGET 3000.0

tb_status dz_integrator(const dz_campaign *c, const tb_model *m, tb_integrator **out)
{
    tb_status st = tb_integrator_create(m, c->rtol, c->rtol * 1e-3, out);
    if (st == TB_OK) st = tb_integrator_set_step_budget(*out, DZ_STEP_BUDGET);
    if (st == TB_OK && (st = tb_integrator_set_fixed_step(*out, c->hmax))) {
        tb_integrator_destroy(*out);
        *out = NULL;
    }
    return st;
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
    if (st == TB_OK) st = dz_integrator(c, &m, &it);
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
    if (st == TB_OK) st = dz_integrator(c, &m, &it);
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
int dz_cmp_longest(const void *a, const void *b)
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
        qsort(jl, (size_t)njobs, sizeof *jl, dz_cmp_longest);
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
void dz_acf_accumulate(const double *res, size_t n, double *s0, double *s1)
{
    for (size_t k = 0; k < n; k++) {
        for (int d = 0; d < 2; d++) {
            double a = res[2 * k + d];
            *s0 += a * a;
            if (k + 1 < n) *s1 += a * res[2 * (k + 1) + d];
        }
    }
}

int dz_timebase_scan(dz_campaign *c, const int *idx, int nidx, double lo, double hi, const dz_params *p, double *starts,
                     int max_starts, int *nstarts, int *npoints)
{
    *nstarts = *npoints = 0;
    // The phase a time base of scale s shifts per unit of s over a late
    // window's lead, where the phase is recorded at t_start
    // (dz_trial_model), and by the window's end. Over a trial from its
    // start the shift grows from 0 and the cost has one valley with
    // ripples (the fit from 1 finds it: a 150 s trial is not scanned);
    // over a lead it jumps, and the cost has a valley every 1/(f lead).
    double D = 0, Dlead = 0;
    for (int i = 0; i < nidx; i++) {
        const dz_trial *t = &c->tr[idx[i]];
        const double lead = t->fit_nu & 1u << DZ_NU_PHASE ? 0 : t->lead_s;
        D = fmax(D, 2 * M_PI * t->pat.freq_hz * (t->t[t->n - 1] + lead));
        Dlead = fmax(Dlead, 2 * M_PI * t->pat.freq_hz * lead);
    }
    // Less than a cycle of the lead over half the range: one valley.
    if (!(0.5 * Dlead * (hi - lo) > 2 * M_PI)) return TB_OK;
    int n = (int)ceil((hi - lo) * 2 * D) + 1; // steps of 1/(2D): a twelfth of a cycle
    if (n > DZ_TIMEBASE_SCAN_MAX) n = DZ_TIMEBASE_SCAN_MAX;
    dz_params *q = malloc((size_t)n * sizeof *q);
    dz_job *jobs = calloc((size_t)n * (size_t)nidx, sizeof *jobs);
    double *ss = malloc((size_t)n * sizeof *ss);
    if (!q || !jobs || !ss) {
        free(q);
        free(jobs);
        free(ss);
        return tb_fail(TB_ERR_NOMEM, "discover: out of memory");
    }
    for (int g = 0; g < n; g++) {
        q[g] = *p;
        q[g].fx.timebase_scale = lo + (hi - lo) * (g + 0.5) / n;
        for (int i = 0; i < nidx; i++) jobs[(size_t)g * nidx + i] = (dz_job){.p = &q[g], .trial = idx[i]};
    }
    dz_run_jobs(c, jobs, n * nidx);
    int st = TB_OK;
    for (int g = 0; g < n; g++) {
        ss[g] = 0;
        for (int i = 0; i < nidx; i++) {
            const dz_job *j = &jobs[(size_t)g * nidx + i];
            if (j->st && j->st != TB_ERR_SOLVER && !st) st = j->st;
            ss[g] += j->ss;
        }
    }
    // The grid's local minima, lowest first (ties by scale): an insertion
    // into the max_starts best so far.
    int best[DZ_TIMEBASE_STARTS_MAX];
    if (max_starts > DZ_TIMEBASE_STARTS_MAX) max_starts = DZ_TIMEBASE_STARTS_MAX;
    for (int g = 0; g < n && st == TB_OK; g++) {
        if ((g > 0 && !(ss[g] < ss[g - 1])) || (g + 1 < n && !(ss[g] <= ss[g + 1]))) continue;
        int k = *nstarts;
        while (k > 0 && ss[g] < ss[best[k - 1]]) k--;
        if (k >= max_starts) continue;
        int last = *nstarts < max_starts ? (*nstarts)++ : max_starts - 1;
        for (int m = last; m > k; m--) best[m] = best[m - 1];
        best[k] = g;
    }
    for (int k = 0; k < *nstarts; k++) starts[k] = q[best[k]].fx.timebase_scale;
    if (st == TB_OK) *npoints = n;
    free(q);
    free(jobs);
    free(ss);
    return st;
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
        dz_acf_accumulate(res + 2 * off, c->tr[idx[i]].n, &s0, &s1);
        off += c->tr[idx[i]].n;
    }
    *ss = s;
    *nsamp = tot;
    if (rho1) *rho1 = s0 > 0 ? s1 / s0 : 0;
    free(jobs);
    free(res);
    return st;
}

