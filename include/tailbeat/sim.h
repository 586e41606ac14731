/// \file sim.h
/// Time integration of the model with SUNDIALS CVODES (Adams, fixed-point).
#ifndef TAILBEAT_SIM_H
#define TAILBEAT_SIM_H

#include <stdbool.h>

#include "tailbeat/model.h"
#include "tailbeat/traj.h"

#ifdef __cplusplus
extern "C" {
#endif

/// Integration options.
typedef struct tb_sim_opts {
    double rtol;           ///< relative tolerance (default 1e-8)
    double atol;           ///< absolute tolerance (default 1e-10)
    double t0_s;           ///< start time (default 0)
    double t1_s;           ///< end time (default 30)
    double dt_out_s;       ///< output interval (default 1/30 s)
    bool has_y0;           ///< start from y0 instead of rest at the origin
    double y0[TB_NSTATE_MAX]; ///< initial state (X, Y, psi, u, v, r[, alpha])
    long max_steps;        ///< per output interval (default 50000)
} tb_sim_opts;

tb_sim_opts tb_sim_opts_default(void);

/// A reusable integrator for one model (opaque).
typedef struct tb_integrator tb_integrator;

/// Creates an integrator; `out` receives it. Destroy with tb_integrator_destroy().
tb_status tb_integrator_create(const tb_model *m, double rtol, double atol, tb_integrator **out);
/// Frees it; accepts NULL.
void tb_integrator_destroy(tb_integrator *it);
/// Changes the tolerances (takes effect at the next run).
tb_status tb_integrator_set_tolerances(tb_integrator *it, double rtol, double atol);
/// Replaces the model (same number of states).
tb_status tb_integrator_set_model(tb_integrator *it, const tb_model *m);

/// Integrates from (t0, y0) to t1. When `nsamp` > 0 the states at the times
/// ts[0..nsamp-1] (increasing, inside [t0, t1]) are written to
/// ys[k * nstate + i]. y1 (may alias y0) receives the state at t1.
tb_status tb_integrator_run(tb_integrator *it, double t0, const double *y0, double t1, double *y1,
                            int nsamp, const double *ts, double *ys);

/// A model parameter whose forward sensitivity dy/dp tb_integrator_run_sens computes.
typedef enum tb_sens_kind {
    TB_SENS_CD,         ///< drag coefficient C_D in use (tb_model.cd)
    TB_SENS_KD,         ///< drag-moment coefficient K_D in use (kg m^2)
    TB_SENS_CL,         ///< lift coefficient in use (1/rad)
    TB_SENS_TAIL_DEPTH, ///< tail depth d (m), through the virtual mass pi/4 rho d^2
    TB_SENS_TERM,       ///< coefficient of a library term (N or N m per unit; the model need not contain it)
    TB_SENS_MODEL       ///< any parameter: the models built at p + h and p - h (same states as the integrator's)
} tb_sens_kind;

typedef struct tb_sens_param {
    tb_sens_kind kind;
    tb_term term;       ///< TB_SENS_TERM: equation and product (its coef is not used)
    double scale;       ///< typical size of the parameter, weighting the sensitivity's error test (0: 1)
    const tb_model *model_plus, *model_minus; ///< TB_SENS_MODEL: the model at p + h and at p - h
    double h;           ///< TB_SENS_MODEL: that step (> 0)
} tb_sens_param;

/// Integrates like tb_integrator_run from (t0, y0) to ts[nsamp-1] and, with
/// CVODES forward sensitivities (staggered fixed-point corrector), the derivatives of the state with respect to the npar
/// parameters: dys[(k * npar + j) * nstate + i] = d y_i(ts[k]) / d p_j, with
/// y0 independent of them; ys (nsamp * nstate) receives the states. The
/// sensitivity right-hand side is J(t, y) s + df/dp with the Jacobian J by
/// central differences (once per call for all parameters) and df/dp of a
/// term's coefficient exact (the term enters (5)-(7) linearly).
tb_status tb_integrator_run_sens(tb_integrator *it, double t0, const double *y0, int nsamp, const double *ts,
                                 double *ys, int npar, const tb_sens_param *par, double *dys);

/// tb_integrator_run_sens from initial sensitivities yS0[j * nstate + i] =
/// d y0_i / d p_j (NULL: zero). A TB_SENS_MODEL parameter's right-hand side
/// J s + df/dp is one central difference along (s, 1):
/// (f(model_plus, y + h s) - f(model_minus, y - h s)) / 2 h.
tb_status tb_integrator_run_sens0(tb_integrator *it, double t0, const double *y0, const double *yS0, int nsamp,
                                  const double *ts, double *ys, int npar, const tb_sens_param *par, double *dys);

/// Whether the sensitivities take part in the error test (default true). Off,
/// the steps are the state's alone (about half as many here): cheaper, with
/// the sensitivities' accuracy no longer controlled.
void tb_integrator_set_sens_errcon(tb_integrator *it, bool on);

/// Fixed steps of at most `hmax` seconds (0: adaptive, the default): each
/// interval between output times in equal steps of an explicit Runge-Kutta
/// method of order 6 (ARKODE's Verner 8-5-6), the sensitivities stacked with
/// the state. The outputs are then a smooth function of the model's
/// parameters and of the output times, as a least-squares fit needs; an
/// adaptive step choice moves them by about its tolerance, discontinuously.
/// The tolerances are not used.
tb_status tb_integrator_set_fixed_step(tb_integrator *it, double hmax);

/// At most 1000 + `per_s` internal steps per second of simulated time in a
/// run (tb_integrator_run, _run_sens, _run_sens0), 0 (the default) for
/// CVODE's cap of 100000 per output time. A run beyond it fails
/// (TB_ERR_SOLVER, CV_TOO_MUCH_WORK) as it would at the cap: a budget ends
/// sooner the runs that go stiff, and those fail anyway. Adaptive steps only.
tb_status tb_integrator_set_step_budget(tb_integrator *it, double per_s);

/// Number of internal steps taken since creation (for benchmarks).
long tb_integrator_steps(const tb_integrator *it);

/// Simulates and writes a trajectory with columns t, x, y, psi, u, v, r,
/// alpha, beta, fhx, fhy, mhz (u, v relative to the ground). Times in the
/// trajectory are recorded times (true time / timebase scale).
tb_status tb_simulate(const tb_model *m, const tb_sim_opts *o, tb_traj *out);

#ifdef __cplusplus
}
#endif
#endif
