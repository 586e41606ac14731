// Time integration with SUNDIALS: the only file that includes SUNDIALS.
// The model is not stiff (its fastest time scale is the tail beat), so the
// integrator is Adams-Moulton with fixed-point iteration (CVODES): no
// Jacobian needed. On request (tb_integrator_set_fixed_step) it is instead an
// explicit Runge-Kutta method of order 6 (ARKODE's ERKStep, Verner 8-5-6) at
// equal steps between the output times: its result is then a smooth function
// of the model's parameters, which an adaptive step choice is not.
// Builds on SUNDIALS 6 and 7 (SUNContext_Create's first argument changed type;
// realtype became sunrealtype).
#include "tailbeat/sim.h"

#include <arkode/arkode_erkstep.h>
#include <cvodes/cvodes.h>
#include <math.h>
#include <nvector/nvector_serial.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sundials/sundials_context.h>
#include <sundials/sundials_version.h>
#include <sunnonlinsol/sunnonlinsol_fixedpoint.h>

// ARKODE's functions shared by its steppers took ARKode names in 7.1, and
// the ERKStep ones are deprecated there.
#if SUNDIALS_VERSION_MAJOR > 7 || (SUNDIALS_VERSION_MAJOR == 7 && SUNDIALS_VERSION_MINOR >= 1)
#define TB_ARK(fn) ARKode##fn
#else
#define TB_ARK(fn) ERKStep##fn
#endif

#if SUNDIALS_VERSION_MAJOR >= 7
#define TB_SUN_COMM SUN_COMM_NULL
#else
#define TB_SUN_COMM NULL
typedef realtype sunrealtype;
#endif

struct tb_integrator {
    tb_model model;
    SUNContext ctx;
    void *cvode;
    N_Vector y;
    SUNNonlinearSolver NLS;
    double rtol, atol;
    double budget_per_s; // internal steps per simulated second a run may take (0: CVODE's cap per output time)
    int initialised;
    long steps;
    int n;
    // Forward sensitivities (tb_integrator_run_sens): allocated for ns_alloc
    // parameters, switched off for plain runs.
    int ns_alloc;
    N_Vector *yS;
    SUNNonlinearSolver NLSsens;
    const tb_sens_param *par;
    double *atolS;
    bool sens_errcon;   // sensitivities in the error test (default true)
    // Fixed steps (hmax > 0): ERKStep on the state and its npar_fixed
    // sensitivities stacked in one vector Y of length erk_len.
    double hmax;
    void *erk;
    N_Vector Y;
    size_t erk_len;
    int npar_fixed;
    // The sensitivity right-hand side's view of each column (sens_core).
    const double **skp;
    double **sdp;
    int np_view;
};

tb_sim_opts tb_sim_opts_default(void)
{
    tb_sim_opts o;
    memset(&o, 0, sizeof o);
    o.rtol = 1e-8;
    o.atol = 1e-10;
    o.t1_s = 30;
    o.dt_out_s = 1.0 / 30;
    o.max_steps = 50000;
    return o;
}

// CVODE's contract: 0 ok, > 0 recoverable, < 0 fatal.
static int rhs(sunrealtype t, N_Vector y, N_Vector ydot, void *user)
{
    const tb_integrator *it = user;
    return tb_model_rhs(&it->model, t, N_VGetArrayPointer(y), N_VGetArrayPointer(ydot), NULL);
}

static void sens_free(tb_integrator *it);
static tb_status erk_run(tb_integrator *it, double t0, const double *y0, const double *yS0, int npar, double t1,
                         int nsamp, const double *ts, double *ys, double *dys, double *y1);

#if SUNDIALS_VERSION_MAJOR < 7
static void silent_handler(int code, const char *module, const char *function, char *msg, void *data)
{
    (void)code; (void)module; (void)function; (void)msg; (void)data; // reported by return codes
}
#endif

void tb_integrator_destroy(tb_integrator *it)
{
    if (!it) return;
    if (it->cvode) sens_free(it);
    if (it->cvode) CVodeFree(&it->cvode);
    if (it->erk) TB_ARK(Free)(&it->erk);
    if (it->Y) N_VDestroy(it->Y);
    free(it->skp);
    if (it->NLS) SUNNonlinSolFree(it->NLS);
    if (it->y) N_VDestroy(it->y);
    if (it->ctx) SUNContext_Free(&it->ctx);
    free(it);
}

tb_status tb_integrator_create(const tb_model *m, double rtol, double atol, tb_integrator **out)
{
    *out = NULL;
    if (!(rtol > 0) || !(atol > 0)) return tb_fail(TB_ERR_INPUT, "integrator: tolerances must be > 0");
    tb_integrator *it = calloc(1, sizeof *it);
    if (!it) return tb_fail(TB_ERR_NOMEM, "integrator: out of memory");
    it->model = *m;
    it->n = m->nstate;
    it->rtol = rtol;
    it->atol = atol;
    it->sens_errcon = true;
    if (SUNContext_Create(TB_SUN_COMM, &it->ctx) != 0) goto fail;
    it->y = N_VNew_Serial(it->n, it->ctx);
    it->NLS = it->y ? SUNNonlinSol_FixedPoint(it->y, 0, it->ctx) : NULL;
    it->cvode = CVodeCreate(CV_ADAMS, it->ctx);
    if (!it->y || !it->NLS || !it->cvode) goto fail;
    N_VConst(0, it->y);
    N_VEnableFusedOps_Serial(it->y, SUNTRUE); // fewer calls per step for this tiny system
    if (CVodeInit(it->cvode, rhs, 0, it->y) != CV_SUCCESS) goto fail;
    if (CVodeSStolerances(it->cvode, rtol, atol) != CV_SUCCESS) goto fail;
    if (CVodeSetUserData(it->cvode, it) != CV_SUCCESS) goto fail;
    if (CVodeSetNonlinearSolver(it->cvode, it->NLS) != CV_SUCCESS) goto fail;
    // Failures are reported through return codes and tb_fail(), not printed.
#if SUNDIALS_VERSION_MAJOR >= 7
    SUNContext_ClearErrHandlers(it->ctx);
#else
    CVodeSetErrHandlerFn(it->cvode, silent_handler, NULL);
#endif
    CVodeSetMaxNumSteps(it->cvode, 100000);
    CVodeSetMaxOrd(it->cvode, 5);
    *out = it;
    return TB_OK;
fail:
    tb_integrator_destroy(it);
    return tb_fail(TB_ERR_NOMEM, "integrator: SUNDIALS could not be set up");
}

tb_status tb_integrator_set_tolerances(tb_integrator *it, double rtol, double atol)
{
    if (!(rtol > 0) || !(atol > 0)) return tb_fail(TB_ERR_INPUT, "integrator: tolerances must be > 0");
    it->rtol = rtol;
    it->atol = atol;
    return CVodeSStolerances(it->cvode, rtol, atol) == CV_SUCCESS ? TB_OK
                                                                 : tb_fail(TB_ERR_SOLVER, "integrator: CVodeSStolerances failed");
}

tb_status tb_integrator_set_step_budget(tb_integrator *it, double per_s)
{
    if (!(per_s >= 0) || !isfinite(per_s)) return tb_fail(TB_ERR_INPUT, "integrator: step budget must be >= 0");
    it->budget_per_s = per_s;
    if (per_s == 0) CVodeSetMaxNumSteps(it->cvode, 100000);
    return TB_OK;
}

#define BUDGET_BASE 1000 // steps every run may take whatever its length

// Before each CVode call of a run from t0 to t1 under a step budget: the
// steps left (CVODE counts those since the run's ReInit) as the call's cap.
// False when none are left.
static bool budget_next(tb_integrator *it, double t0, double t1)
{
    if (!(it->budget_per_s > 0)) return true;
    long used = 0;
    CVodeGetNumSteps(it->cvode, &used);
    const long left = BUDGET_BASE + (long)(it->budget_per_s * (t1 - t0)) - used;
    if (left <= 0) return false;
    CVodeSetMaxNumSteps(it->cvode, left);
    return true;
}

tb_status tb_integrator_set_model(tb_integrator *it, const tb_model *m)
{
    if (m->nstate != it->n) return tb_fail(TB_ERR_USAGE, "integrator: model has %d states, integrator %d", m->nstate, it->n);
    it->model = *m;
    return TB_OK;
}

long tb_integrator_steps(const tb_integrator *it) { return it->steps; }

tb_status tb_integrator_set_fixed_step(tb_integrator *it, double hmax)
{
    if (!(hmax >= 0) || !isfinite(hmax)) return tb_fail(TB_ERR_INPUT, "integrator: fixed step bound must be finite and >= 0, got %g", hmax);
    it->hmax = hmax;
    return TB_OK;
}

void tb_integrator_set_sens_errcon(tb_integrator *it, bool on) { it->sens_errcon = on; }

tb_status tb_integrator_run(tb_integrator *it, double t0, const double *y0, double t1, double *y1,
                            int nsamp, const double *ts, double *ys)
{
    if (it->hmax > 0) return erk_run(it, t0, y0, NULL, 0, t1, nsamp, ts, ys, NULL, y1);
    double *yy = N_VGetArrayPointer(it->y);
    memcpy(yy, y0, (size_t)it->n * sizeof(double));
    if (CVodeReInit(it->cvode, t0, it->y) != CV_SUCCESS)
        return tb_fail(TB_ERR_SOLVER, "integrator: CVodeReInit failed");
    if (it->ns_alloc > 0) CVodeSensToggleOff(it->cvode);
    CVodeSetStopTime(it->cvode, t1);
    CVodeSetInitStep(it->cvode, (t1 - t0) * 1e-3); // skips most of the start-up ramp
    sunrealtype t = t0;
    int k = 0;
    while (k < nsamp && ts[k] <= t0) { memcpy(ys + (size_t)k * it->n, y0, (size_t)it->n * sizeof(double)); k++; }
    for (; k <= nsamp; k++) {
        double target = k < nsamp ? ts[k] : t1;
        if (target > t1) target = t1;
        if (target > t) {
            int flag = budget_next(it, t0, t1) ? CVode(it->cvode, target, it->y, &t, CV_NORMAL) : CV_TOO_MUCH_WORK;
            if (flag < 0) {
                long ns = 0;
                CVodeGetNumSteps(it->cvode, &ns);
                it->steps += ns;
                char *name = CVodeGetReturnFlagName(flag); // malloc'd by SUNDIALS: ours to free
                tb_status st = tb_fail(TB_ERR_SOLVER, "integrator: CVODE failed at t = %.6g s (flag %d: %s)", (double)t, flag,
                                       name ? name : "?");
                free(name);
                return st;
            }
        }
        if (k < nsamp) memcpy(ys + (size_t)k * it->n, yy, (size_t)it->n * sizeof(double));
    }
    long ns = 0;
    CVodeGetNumSteps(it->cvode, &ns);
    it->steps += ns;
    memcpy(y1, yy, (size_t)it->n * sizeof(double));
    return TB_OK;
}

// --- forward sensitivities ---------------------------------------------------

#define DQ_REL 6e-6 // ~ cube root of the rounding unit: central differences good to ~1e-10

// Typical size of each state component (m, m, rad, m/s, m/s, rad/s, rad), so
// that a difference step never shrinks to nothing at a zero.
static const double YTYP[TB_NSTATE_MAX] = {1, 1, 1, 0.1, 0.1, 1, 0.3};

// df/dp of a base coefficient, by central differences on a copy of the model.
static int dfdp_base(const tb_integrator *it, const tb_sens_param *p, double t, const double *y, double *out)
{
    tb_model m = it->model;
    double *slot = p->kind == TB_SENS_CD ? &m.cd : p->kind == TB_SENS_KD ? &m.kd : p->kind == TB_SENS_CL ? &m.cl : &m.tail_d;
    const double v0 = *slot;
    const double h = DQ_REL * fmax(fabs(v0), p->scale > 0 ? p->scale : 1e-3);
    double fp[TB_NSTATE_MAX], fm[TB_NSTATE_MAX];
    *slot = v0 + h;
    if (p->kind == TB_SENS_TAIL_DEPTH) m.mt = 0.25 * M_PI * m.rho * m.tail_d * m.tail_d;
    if (tb_model_rhs(&m, t, y, fp, NULL)) return 1;
    *slot = v0 - h;
    if (p->kind == TB_SENS_TAIL_DEPTH) m.mt = 0.25 * M_PI * m.rho * m.tail_d * m.tail_d;
    if (tb_model_rhs(&m, t, y, fm, NULL)) return 1;
    for (int i = 0; i < it->n; i++) out[i] = (fp[i] - fm[i]) / (2 * h);
    return 0;
}

// The state Jacobian J = df/dy by central differences. The model does not
// depend on the position (X, Y): those two columns are zero.
static int jacobian(const tb_integrator *it, double t, const double *y, double J[TB_NSTATE_MAX][TB_NSTATE_MAX])
{
    const int n = it->n;
    double yp[TB_NSTATE_MAX], fp[TB_NSTATE_MAX], fm[TB_NSTATE_MAX];
    memcpy(yp, y, (size_t)n * sizeof(double));
    for (int i = 0; i < n; i++) J[i][0] = J[i][1] = 0;
    for (int j = 2; j < n; j++) {
        const double h = DQ_REL * fmax(fabs(y[j]), YTYP[j]);
        yp[j] = y[j] + h;
        if (tb_model_rhs(&it->model, t, yp, fp, NULL)) return 1;
        yp[j] = y[j] - h;
        if (tb_model_rhs(&it->model, t, yp, fm, NULL)) return 1;
        yp[j] = y[j];
        for (int i = 0; i < n; i++) J[i][j] = (fp[i] - fm[i]) / (2 * h);
    }
    return 0;
}

// CVODES's sensitivity right-hand side for all parameters at once:
// ds_k/dt = J s_k + df/dp_k. A term's df/dc is phi(x) times the response g_e
// to a unit force in its equation e, exact because forces enter (5)-(7)
// linearly ahead of the added-mass solve.
static int sens_core(const tb_integrator *it, int Ns, double t, const double *yy, const double *f0,
                     const double *const *skp, double *const *sdp)
{
    const int n = it->n;
    double J[TB_NSTATE_MAX][TB_NSTATE_MAX];
    bool need_j = false;
    for (int k = 0; k < Ns; k++) need_j |= it->par[k].kind != TB_SENS_MODEL;
    if (need_j && jacobian(it, t, yy, J)) return 1;
    double g[3][TB_NSTATE_MAX];
    bool have_g[3] = {false, false, false};
    double x[TB_TERM_NVAR];
    tb_model_term_vars(&it->model, t, yy, x);
    for (int k = 0; k < Ns; k++) {
        const tb_sens_param *p = &it->par[k];
        double dfdp[TB_NSTATE_MAX] = {0};
        if (p->kind == TB_SENS_MODEL) {
            const double *sk = skp[k];
            double yp[TB_NSTATE_MAX], ym[TB_NSTATE_MAX], fp[TB_NSTATE_MAX], fm[TB_NSTATE_MAX];
            for (int i = 0; i < n; i++) {
                yp[i] = yy[i] + p->h * sk[i];
                ym[i] = yy[i] - p->h * sk[i];
            }
            if (tb_model_rhs(p->model_plus, t, yp, fp, NULL) || tb_model_rhs(p->model_minus, t, ym, fm, NULL)) return 1;
            double *sd = sdp[k];
            for (int i = 0; i < n; i++) sd[i] = (fp[i] - fm[i]) / (2 * p->h);
            continue;
        }
        if (p->kind == TB_SENS_TERM) {
            const int e = p->term.eq;
            if (!have_g[e]) {
                tb_model_extra ex = {{0, 0, 0}};
                ex.force[e] = 1;
                double f1[TB_NSTATE_MAX];
                if (tb_model_rhs_extra(&it->model, t, yy, &ex, f1, NULL)) return 1;
                for (int i = 0; i < n; i++) g[e][i] = f1[i] - f0[i];
                have_g[e] = true;
            }
            const double phi = tb_term_eval(&p->term, x);
            for (int i = 0; i < n; i++) dfdp[i] = phi * g[e][i];
        } else if (dfdp_base(it, p, t, yy, dfdp)) {
            return 1;
        }
        const double *sk = skp[k];
        double *sd = sdp[k];
        for (int i = 0; i < n; i++) {
            double a = dfdp[i];
            for (int j = 2; j < n; j++) a += J[i][j] * sk[j];
            sd[i] = a;
        }
    }
    return 0;
}

// Room for the column views of npar sensitivities.
static int sens_views(tb_integrator *it, int npar)
{
    if (npar <= it->np_view) return 0;
    void *v = realloc(it->skp, 2 * (size_t)npar * sizeof(double *));
    if (!v) return 1;
    it->skp = v;
    it->sdp = (double **)(it->skp + npar);
    it->np_view = npar;
    return 0;
}

// CVODES's sensitivity right-hand side: sens_core on its vectors.
static int sens_rhs(int Ns, sunrealtype t, N_Vector y, N_Vector ydot, N_Vector *yS, N_Vector *ySdot, void *user,
                    N_Vector tmp1, N_Vector tmp2)
{
    (void)tmp1; (void)tmp2;
    tb_integrator *it = user;
    for (int k = 0; k < Ns; k++) {
        it->skp[k] = N_VGetArrayPointer(yS[k]);
        it->sdp[k] = N_VGetArrayPointer(ySdot[k]);
    }
    return sens_core(it, Ns, t, N_VGetArrayPointer(y), N_VGetArrayPointer(ydot), it->skp, it->sdp);
}

// --- fixed steps -------------------------------------------------------------

// ERKStep's right-hand side: the state's, then each stacked sensitivity's.
static int erk_rhs(sunrealtype t, N_Vector Y, N_Vector Ydot, void *user)
{
    tb_integrator *it = user;
    const int n = it->n;
    double *y = N_VGetArrayPointer(Y), *f = N_VGetArrayPointer(Ydot);
    if (tb_model_rhs(&it->model, t, y, f, NULL)) return 1;
    for (int k = 0; k < it->npar_fixed; k++) {
        it->skp[k] = y + (size_t)(k + 1) * (size_t)n;
        it->sdp[k] = f + (size_t)(k + 1) * (size_t)n;
    }
    return it->npar_fixed > 0 ? sens_core(it, it->npar_fixed, t, y, f, it->skp, it->sdp) : 0;
}

// ERKStep for a stacked vector of len values (made anew when len changes).
static tb_status erk_setup(tb_integrator *it, size_t len)
{
    if (it->erk && it->erk_len == len) return TB_OK;
    if (it->erk) TB_ARK(Free)(&it->erk);
    if (it->Y) N_VDestroy(it->Y);
    it->erk_len = 0;
    it->Y = N_VNew_Serial((sunindextype)len, it->ctx);
    if (!it->Y) return tb_fail(TB_ERR_NOMEM, "integrator: out of memory for %zu stacked states", len);
    N_VConst(0, it->Y);
    it->erk = ERKStepCreate(erk_rhs, 0, it->Y, it->ctx);
    if (!it->erk || TB_ARK(SetUserData)(it->erk, it) != ARK_SUCCESS || ERKStepSetTableNum(it->erk, ARKODE_VERNER_8_5_6) != ARK_SUCCESS)
        return tb_fail(TB_ERR_SOLVER, "integrator: ARKODE's ERKStep could not be set up");
#if SUNDIALS_VERSION_MAJOR < 7
    ERKStepSetErrHandlerFn(it->erk, silent_handler, NULL);
#endif
    TB_ARK(SetMaxNumSteps)(it->erk, 1000000);
    it->erk_len = len;
    return TB_OK;
}

// tb_integrator_run / run_sens0 at fixed steps: each output interval in
// equal steps of at most hmax, each interval's first at its start (the
// method is one-step: a reset loses nothing). npar = 0: the state alone.
static tb_status erk_run(tb_integrator *it, double t0, const double *y0, const double *yS0, int npar, double t1,
                         int nsamp, const double *ts, double *ys, double *dys, double *y1)
{
    const int n = it->n;
    tb_status st = erk_setup(it, (size_t)n * (size_t)(1 + npar));
    if (st == TB_OK && sens_views(it, npar)) st = tb_fail(TB_ERR_NOMEM, "integrator: out of memory for %d sensitivities", npar);
    if (st) return st;
    it->npar_fixed = npar;
    double *Y = N_VGetArrayPointer(it->Y);
    memcpy(Y, y0, (size_t)n * sizeof(double));
    for (int j = 0; j < npar; j++)
        if (yS0) memcpy(Y + (size_t)(j + 1) * n, yS0 + (size_t)j * n, (size_t)n * sizeof(double));
        else memset(Y + (size_t)(j + 1) * n, 0, (size_t)n * sizeof(double));
    const size_t blk = (size_t)npar * (size_t)n;
    double t = t0;
    for (int k = 0; k <= nsamp; k++) {
        double target = k < nsamp ? ts[k] : t1;
        if (target > t1) target = t1;
        if (target > t) {
            const double m = fmax(1, ceil((target - t) / it->hmax - 1e-9));
            sunrealtype tr = t;
            int flag = TB_ARK(Reset)(it->erk, t, it->Y);
            if (flag >= 0) flag = TB_ARK(SetFixedStep)(it->erk, (target - t) / m);
            if (flag >= 0) flag = TB_ARK(SetStopTime)(it->erk, target);
            long n0 = 0, n1 = 0; // (whether ERKStepReset clears the count or not)
            TB_ARK(GetNumSteps)(it->erk, &n0);
            if (flag >= 0) flag = TB_ARK(Evolve)(it->erk, target, it->Y, &tr, ARK_NORMAL);
            TB_ARK(GetNumSteps)(it->erk, &n1);
            it->steps += n1 - n0;
            if (flag < 0) {
                char *name = TB_ARK(GetReturnFlagName)(flag); // malloc'd by SUNDIALS: ours to free
                st = tb_fail(TB_ERR_SOLVER, "integrator: ERKStep failed at t = %.6g s (flag %d: %s)", (double)tr, flag, name ? name : "?");
                free(name);
                return st;
            }
            t = target;
        }
        if (k == nsamp) break;
        memcpy(ys + (size_t)k * n, Y, (size_t)n * sizeof(double));
        if (dys) memcpy(dys + (size_t)k * blk, Y + n, blk * sizeof(double));
    }
    if (y1) memcpy(y1, Y, (size_t)n * sizeof(double));
    return TB_OK;
}

static void sens_free(tb_integrator *it)
{
    if (it->ns_alloc > 0) CVodeSensFree(it->cvode);
    if (it->yS) N_VDestroyVectorArray(it->yS, it->ns_alloc);
    if (it->NLSsens) SUNNonlinSolFree(it->NLSsens);
    free(it->atolS);
    it->yS = NULL;
    it->NLSsens = NULL;
    it->atolS = NULL;
    it->ns_alloc = 0;
}

// Sensitivities on for npar parameters, from yS0 (NULL: zero; after CVodeReInit).
static void sens_start(tb_integrator *it, int npar, const double *yS0)
{
    for (int j = 0; j < npar; j++)
        if (yS0) memcpy(N_VGetArrayPointer(it->yS[j]), yS0 + (size_t)j * (size_t)it->n, (size_t)it->n * sizeof(double));
        else N_VConst(0, it->yS[j]);
}

static tb_status sens_setup(tb_integrator *it, int npar, const tb_sens_param *par, const double *yS0)
{
    if (sens_views(it, npar)) return tb_fail(TB_ERR_NOMEM, "integrator: out of memory for %d sensitivities", npar);
    if (npar != it->ns_alloc) {
        sens_free(it);
        it->yS = N_VCloneVectorArray(npar, it->y);
        it->atolS = malloc((size_t)npar * sizeof *it->atolS);
        if (!it->yS || !it->atolS) {
            if (it->yS) N_VDestroyVectorArray(it->yS, npar);
            free(it->atolS);
            it->yS = NULL;
            it->atolS = NULL;
            return tb_fail(TB_ERR_NOMEM, "integrator: out of memory for %d sensitivities", npar);
        }
        sens_start(it, npar, yS0);
        if (CVodeSensInit(it->cvode, npar, CV_STAGGERED, sens_rhs, it->yS) != CV_SUCCESS) {
            N_VDestroyVectorArray(it->yS, npar);
            free(it->atolS);
            it->yS = NULL;
            it->atolS = NULL;
            return tb_fail(TB_ERR_SOLVER, "integrator: CVodeSensInit failed for %d parameters", npar);
        }
        it->ns_alloc = npar;
        it->NLSsens = SUNNonlinSol_FixedPointSens(npar, it->y, 0, it->ctx);
        if (!it->NLSsens || CVodeSetNonlinearSolverSensStg(it->cvode, it->NLSsens) != CV_SUCCESS)
            return tb_fail(TB_ERR_SOLVER, "integrator: no fixed-point solver for the sensitivities");
    } else {
        sens_start(it, npar, yS0);
        if (CVodeSensReInit(it->cvode, CV_STAGGERED, it->yS) != CV_SUCCESS)
            return tb_fail(TB_ERR_SOLVER, "integrator: CVodeSensReInit failed");
    }
    it->par = par;
    for (int j = 0; j < npar; j++) it->atolS[j] = it->atol / (par[j].scale > 0 ? par[j].scale : 1);
    if (CVodeSensSStolerances(it->cvode, it->rtol, it->atolS) != CV_SUCCESS || CVodeSetSensErrCon(it->cvode, it->sens_errcon ? SUNTRUE : SUNFALSE) != CV_SUCCESS)
        return tb_fail(TB_ERR_SOLVER, "integrator: sensitivity tolerances refused");
    return TB_OK;
}

static tb_status check_sens_params(const tb_integrator *it, int npar, const tb_sens_param *par)
{
    if (npar < 1 || npar > 10000) return tb_fail(TB_ERR_USAGE, "integrator: %d sensitivity parameters", npar);
    for (int j = 0; j < npar; j++) {
        if (par[j].kind < TB_SENS_CD || par[j].kind > TB_SENS_MODEL)
            return tb_fail(TB_ERR_USAGE, "integrator: sensitivity parameter %d has no kind", j);
        if (par[j].kind == TB_SENS_TERM && (par[j].term.eq < TB_EQ_SURGE || par[j].term.eq > TB_EQ_YAW))
            return tb_fail(TB_ERR_USAGE, "integrator: sensitivity parameter %d: term without an equation", j);
        if (par[j].kind == TB_SENS_MODEL &&
            (!par[j].model_plus || !par[j].model_minus || !(par[j].h > 0) || !isfinite(par[j].h) ||
             par[j].model_plus->nstate != it->n || par[j].model_minus->nstate != it->n))
            return tb_fail(TB_ERR_USAGE, "integrator: sensitivity parameter %d: needs two models of %d states and a step > 0", j, it->n);
        if (!(par[j].scale >= 0) || !isfinite(par[j].scale))
            return tb_fail(TB_ERR_USAGE, "integrator: sensitivity parameter %d: scale must be finite and >= 0", j);
    }
    if (it->model.tail_d <= 0)
        for (int j = 0; j < npar; j++)
            if (par[j].kind == TB_SENS_TAIL_DEPTH) return tb_fail(TB_ERR_USAGE, "integrator: tail depth sensitivity of a model without a tail");
    return TB_OK;
}

tb_status tb_integrator_run_sens(tb_integrator *it, double t0, const double *y0, int nsamp, const double *ts,
                                 double *ys, int npar, const tb_sens_param *par, double *dys)
{
    return tb_integrator_run_sens0(it, t0, y0, NULL, nsamp, ts, ys, npar, par, dys);
}

tb_status tb_integrator_run_sens0(tb_integrator *it, double t0, const double *y0, const double *yS0, int nsamp,
                                  const double *ts, double *ys, int npar, const tb_sens_param *par, double *dys)
{
    tb_status st = check_sens_params(it, npar, par);
    if (st) return st;
    if (nsamp < 1) return tb_fail(TB_ERR_USAGE, "integrator: no output times");
    const int n = it->n;
    const double t1 = ts[nsamp - 1];
    if (it->hmax > 0) {
        it->par = par;
        return erk_run(it, t0, y0, yS0, npar, t1, nsamp, ts, ys, dys, NULL);
    }
    double *yy = N_VGetArrayPointer(it->y);
    memcpy(yy, y0, (size_t)n * sizeof(double));
    if (CVodeReInit(it->cvode, t0, it->y) != CV_SUCCESS) return tb_fail(TB_ERR_SOLVER, "integrator: CVodeReInit failed");
    if ((st = sens_setup(it, npar, par, yS0))) return st;
    CVodeSetStopTime(it->cvode, t1);
    CVodeSetInitStep(it->cvode, (t1 - t0) * 1e-3);
    sunrealtype t = t0;
    const size_t blk = (size_t)npar * (size_t)n;
    for (int k = 0; k < nsamp && st == TB_OK; k++) {
        if (ts[k] > t) {
            int flag = budget_next(it, t0, t1) ? CVode(it->cvode, ts[k], it->y, &t, CV_NORMAL) : CV_TOO_MUCH_WORK;
            if (flag >= 0) flag = CVodeGetSens(it->cvode, &t, it->yS);
            if (flag < 0) {
                char *name = CVodeGetReturnFlagName(flag); // malloc'd by SUNDIALS: ours to free
                st = tb_fail(TB_ERR_SOLVER, "integrator: CVODES sensitivities failed at t = %.6g s (flag %d: %s)", (double)t,
                             flag, name ? name : "?");
                free(name);
                break;
            }
        }
        memcpy(ys + (size_t)k * n, yy, (size_t)n * sizeof(double));
        for (int j = 0; j < npar; j++) {
            double *d = dys + (size_t)k * blk + (size_t)j * n;
            if (ts[k] > t0) memcpy(d, N_VGetArrayPointer(it->yS[j]), (size_t)n * sizeof(double));
            else if (yS0) memcpy(d, yS0 + (size_t)j * n, (size_t)n * sizeof(double));
            else memset(d, 0, (size_t)n * sizeof(double));
        }
    }
    long ns = 0;
    CVodeGetNumSteps(it->cvode, &ns);
    it->steps += ns;
    return st;
}

tb_status tb_simulate(const tb_model *m, const tb_sim_opts *o, tb_traj *out)
{
    if (!(o->t1_s > o->t0_s)) return tb_fail(TB_ERR_INPUT, "sim: end time %g must be after start time %g", o->t1_s, o->t0_s);
    if (!(o->dt_out_s > 0)) return tb_fail(TB_ERR_INPUT, "sim: output interval must be > 0, got %g", o->dt_out_s);
    double nout_d = floor((o->t1_s - o->t0_s) / o->dt_out_s + 1e-9) + 1;
    if (nout_d > 5e7) return tb_fail(TB_ERR_INPUT, "sim: %g output samples is too many", nout_d);
    // One sample (the initial state) is not a trajectory any reader accepts.
    if (nout_d < 2)
        return tb_fail(TB_ERR_INPUT, "sim: output interval %g s is longer than the run (%g to %g s): no sample after the start",
                       o->dt_out_s, o->t0_s, o->t1_s);
    size_t nout = (size_t)nout_d;
    const int n = m->nstate;
    double y[TB_NSTATE_MAX] = {0};
    if (o->has_y0) memcpy(y, o->y0, sizeof y);
    else if (n == 7) { // the servo at rest where the command starts
        double cmd[3];
        tb_model_tail_cmd(m, o->t0_s, cmd);
        y[6] = cmd[0];
    }
    for (int i = 0; i < n; i++)
        if (!isfinite(y[i])) return tb_fail(TB_ERR_INPUT, "sim: initial state component %d is not finite", i);
    const double cx = m->opts.fx.current_vx_mps, cy = m->opts.fx.current_vy_mps;
    if (o->has_y0 && (cx != 0 || cy != 0)) { // given ground velocities -> relative to the water
        double cp = cos(y[2]), sp = sin(y[2]);
        y[3] -= cp * cx + sp * cy;
        y[4] -= -sp * cx + cp * cy;
    }
    tb_integrator *it = NULL;
    tb_status st = tb_integrator_create(m, o->rtol, o->atol, &it);
    if (st) return st;
    unsigned mask = 0;
    for (int c = TB_COL_PSI; c <= TB_COL_MHZ; c++) mask |= 1u << c;
    if ((st = tb_traj_init(out, mask)) == TB_OK) st = tb_traj_reserve(out, nout);
    double scale = m->opts.fx.timebase_scale;
    double *ts = malloc(nout * sizeof *ts), *ys = malloc(nout * (size_t)n * sizeof *ys);
    if (!ts || !ys) st = st ? st : tb_fail(TB_ERR_NOMEM, "sim: out of memory for %zu samples", nout);
    if (st == TB_OK && nout > 0) {
        for (size_t k = 0; k < nout; k++) ts[k] = o->t0_s + (double)k * o->dt_out_s;
        st = tb_integrator_run(it, o->t0_s, y, ts[nout - 1], y, (int)nout, ts, ys);
        if (st) {
            char where[160];
            snprintf(where, sizeof where, "sim (pattern bias %g deg, amplitude %g deg, %g Hz)",
                     m->pat.bias_rad * 180 / M_PI, m->pat.amp_rad * 180 / M_PI, m->pat.freq_hz);
            tb_error_prefix(where);
        }
    }
    for (size_t k = 0; k < nout && st == TB_OK; k++) {
        const double *yk = ys + k * (size_t)n;
        double yd[TB_NSTATE_MAX];
        tb_forces fo;
        if (tb_model_rhs(m, ts[k], yk, yd, &fo) != 0) {
            st = tb_fail(TB_ERR_SOLVER, "sim: state not finite at t = %g s", ts[k]);
            break;
        }
        double cp = cos(yk[2]), sp = sin(yk[2]);
        double row[TB_NCOL];
        for (int c = 0; c < TB_NCOL; c++) row[c] = NAN;
        row[TB_COL_T] = ts[k] / scale;
        row[TB_COL_X] = yk[0];
        row[TB_COL_Y] = yk[1];
        row[TB_COL_PSI] = yk[2];
        row[TB_COL_U] = yk[3] + cp * cx + sp * cy;  // ground-relative, as measured
        row[TB_COL_V] = yk[4] - sp * cx + cp * cy;
        row[TB_COL_R] = yk[5];
        row[TB_COL_ALPHA] = fo.alpha;
        row[TB_COL_BETA] = fo.beta;
        row[TB_COL_FHX] = fo.fhx;
        row[TB_COL_FHY] = fo.fhy;
        row[TB_COL_MHZ] = fo.mhz;
        st = tb_traj_push(out, row);
    }
    free(ts);
    free(ys);
    tb_integrator_destroy(it);
    if (st) tb_traj_free(out);
    return st;
}
