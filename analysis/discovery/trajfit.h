// Whole-trajectory fitting of the model to a campaign (private to analysis/):
// the trials as loaded for discovery, the simulate-and-align evaluator run on
// worker threads, and a GSL nonlinear least-squares fit of any subset of the
// base coefficients and effect parameters.
#ifndef TB_TRAJFIT_H
#define TB_TRAJFIT_H

#include <stdbool.h>
#include <stddef.h>

#include <gsl/gsl_matrix.h>

#include "tailbeat/campaign.h"
#include "tailbeat/discover.h"
#include "tailbeat/model.h"
#include "tailbeat/robot.h"
#include "tailbeat/sim.h"

// Per-trial nuisance parameters: the command's tail-beat phase at t_start
// and the water-relative body velocities there. Fitted per trial, never
// counted as effects.
enum { DZ_NU_PHASE, DZ_NU_U, DZ_NU_V, DZ_NU_R, DZ_NNU };
typedef struct dz_nuis {
    double v[DZ_NNU];    // phase (rad), u0, v0 (m/s), r0 (rad/s)
} dz_nuis;

// Coefficient laws (laws.h): base coefficient i (C_D, K_D, C_Lbeta, tail
// depth) plus law[i][f] times pattern factor f of each trial.
#define DZ_LAW_COEFS TB_LAW_NCOEF     // (the model's laws, tailbeat/model.h)
#define DZ_LAW_FACTORS TB_LAW_NFACTOR

// Everything the evaluator varies: the base coefficients and the effects.
typedef struct dz_params {
    double cd, kd, cl;   // C_D, K_D (kg m^2), C_Lbeta (1/rad)
    double tail_d;       // tail depth (m): sets the tail's virtual mass
    // A robot of unknown mass (0: the robot's own values). The surge mass
    // m1 = m_b + m_ax stays the robot's (the overall mass scale is not
    // identifiable with free force coefficients); these set the others.
    double m2_m1;        // sway/surge added-mass ratio (m_b + m_ay)/(m_b + m_ax)
    double j3_m1;        // yaw inertia relative to the surge mass (J_bz + J_az)/(m_b + m_ax) (m^2)
    double tail_l;       // tail length L (m)
    tb_effects fx;
    double law[DZ_LAW_COEFS][DZ_LAW_FACTORS]; // slopes c1 of the coefficient laws (0: none; laws.h)
    // Per-trial nuisances, indexed by trial (borrowed; NULL: each trial's
    // loaded phase and initial velocities, nothing fitted). dz_fit updates
    // the fitted entries of nu and, when not NULL, their SEs in nu_se.
    dz_nuis *nu, *nu_se;
} dz_params;

// One trial's samples after t_start (valid positions only).
typedef struct dz_trial {
    int index;           // manifest row
    tb_pattern pat;
    size_t n;
    double *t;           // recorded time since t_start (s)
    double *x, *y;       // measured position (m)
    double *psi;         // measured heading (rad) or NULL
    double *u, *v, *r;   // measured body velocities (over ground, m/s and rad/s per recorded second; NaN where
                         // missing) or NULL
    double uvr0[3];      // initial body velocities: measured (over ground, per recorded second, with a measured
                         // heading), else water-relative (estimated from the track, or rest)
    // Measured start (start 'm'): robust estimates at t_start from the file's own columns (a local quadratic
    // over the first quarter beat) of u, v, r and the heading psi, their standard errors and the per-sample
    // scatter of each column about its smooth course. A fitted u0, v0, r0 has a prior row
    // (value - meas0) noise_m / meas0_se beside the position residuals.
    double meas0[4], meas0_se[4], meas_sd[4]; // u, v (m/s), r (rad/s), psi (rad); se 0: no prior
    double t0_file_s;    // the file's time of t = 0: t_start, or the first sample of a window recorded in motion
                         // from well after t_start, simulated from there (trials.c)
    double lead_s;       // recorded seconds from t_start to that first sample (0 otherwise): a recorded phase was
                         // advanced over them at the recorded rate, and a time base advances it further
    double noise_m;      // this trial's position noise (m per coordinate, robust second differences)
    double phase_alt_dchi2; // the last phase scan: chi^2 of the best other mode (phase > 45 deg away) less the
                            // best's (inf: every start led to one mode)
    unsigned fit_nu;     // nuisances fitted for this trial (bits 1 << DZ_NU_x) when dz_params.nu is set
    char start;          // initial state: 'r' at rest, 'm' measured, 'e' estimated from the track
    bool rest_fitted;    // 'r' judged from the track alone: the servo starts from rest, the starting velocities
                         // are fitted from 0 (at rest over ground or in the water: the track cannot tell)
    int discounted;      // samples rejected as tracking glitches
    bool heldout;
    int group;
    double fs_hz;        // median sampling rate
} dz_trial;

// How the fits of a discovery ended (dz_fit counts each call): by their
// convergence test, or at the iteration cap. Shared by the copies of a
// campaign that threads fit on.
typedef struct dz_convergence {
    _Atomic int fits, converged, at_cap;
    _Atomic int on_bound; // converged with a global held on a bound (trajfit_lsq.c)
    _Atomic int by_kind[TB_FIT_KINDS][3]; // fits, converged, at cap of each tb_fit_kind
} dz_convergence;

typedef struct dz_campaign {
    int n;
    dz_trial *tr;
    int ngroups;
    tb_robot robot;      // masses and geometry; cd, kd, cl_beta come from dz_params
    tb_model_opts model; // the model variant of every simulation (drag law, lift law, body motion)
    double rtol;
    double hmax;         // every simulation in fixed steps of at most this (s); 0: adaptive at rtol
    int threads;
    long nsim;           // simulations run (counted by dz_run_jobs)
    size_t nmax;         // largest trial
    bool jac_fd;         // fit Jacobians by forward differences of whole simulations instead of sensitivities
    double prior_scale;  // widening of every measured-start prior (<= 1: none; set once by dz_fit, see trajfit.c)
    double speed_mps;    // typical speed over ground (median of the trials'), and the largest |bias| (rad):
    double bias_max_rad; // what the listed effects' physical ranges are judged against
    dz_convergence *conv; // where dz_fit counts its fits (NULL: not counted)
    int fit_kind;        // the tb_fit_kind they count as (set by the stage that fits)
    bool rss_only;       // dz_fit skips the Jacobian after its last step: the fit's values, RSS and n_eff are
                         // its own, its SEs and VIFs the point's before (for fits read for their RSS alone)
    bool forecast_decides; // trials in motion are held-out scored by their forecast (else it is only reported)
    double forecast_from_s; // the forecast score's first part (s since t_start; 0: no forecast, forecast.h)
    long nsim_forecast;  // simulations the forecasts ran (not in nsim: scoring them changes no fit)
} dz_campaign;

// An integrator for one of the campaign's simulations (its tolerances or
// fixed steps).
tb_status dz_integrator(const dz_campaign *c, const tb_model *m, tb_integrator **out);

// Aligned model track of one trial (arrays of tr->n, caller-owned).
typedef struct dz_track {
    double *x, *y, *psi; // model position and heading after the rigid alignment
    double *u, *r;       // model surge speed (m/s, water-relative) and yaw rate
    double theta, px, py; // alignment: rotation (rad) and translation (m)
} dz_track;

// One simulation job: trial `trial` under `p`; `res` (2 n, may be NULL)
// receives (meas - model) x, y interleaved; `track` (may be NULL) the track.
typedef struct dz_job {
    const dz_params *p;
    int trial;
    double *res;
    dz_track *track;
    double ss;           // sum of squared residuals
    int st;              // tb_status
    // A Jacobian job (jac != NULL): one CVODES forward-sensitivity solve
    // gives jac[k * ncol + c] = d res_k / d x_c for ncol columns, whose
    // parameters at x + h and x - h (the fit's scaled coordinates) are
    // colp[c] and colm[c]; res is needed too. Fails (st != 0, nothing
    // penalised) where the sensitivities cannot be had.
    int ncol;
    const dz_params *const *colp, *const *colm;
    double h;
    double *jac;
} dz_job;

// The model of trial `trial` under p and its initial state y0
// (TB_NSTATE_MAX; water frame, with p->nu's phase and initial velocities
// when set), exactly as the evaluator simulates it.
tb_status dz_trial_model(const dz_campaign *c, const dz_params *p, int trial, tb_model *m, double *y0);

// The tail command's phase (rad) at trial `trial`'s first sample under p,
// as dz_trial_model simulates it: the fitted phase, else the recorded one
// carried over a late window's lead at the time base's rate.
double dz_trial_phase(const dz_campaign *c, const dz_params *p, int trial);

// Closed-form rigid alignment (2-D Procrustes) of a model track in the
// water's frame, X[k stride], Y[k stride] at the trial's samples, to its
// measured positions less a current's drift (cx, cy) ts[k]: the rotation th
// (rad) and translation (px, py) (m) that minimise the 2-D error.
void dz_rigid_align(const dz_trial *t, const double *ts, double cx, double cy, const double *X, const double *Y,
                    size_t stride, double *th, double *px, double *py);

// Runs the jobs on c->threads threads. Failed jobs have st != 0 and their
// residuals set to a large penalty (so a fit rejects the step).
void dz_run_jobs(dz_campaign *c, dz_job *jobs, int njobs);

// A free parameter: a double inside dz_params, fitted as x = value / scale,
// or with `logc` (a positive coefficient, lo > 0) as x = ln(value / scale);
// x reflects at `lo` and at the field's physical upper bound, if it has one
// (dz_param_upper), to keep it physical.
typedef struct dz_pdesc {
    const char *name;
    size_t off;
    double scale, lo;
    bool logc;
} dz_pdesc;

// d value / d x of the parameter at `value`: its scale, or with logc the value.
double dz_pdesc_unit(const dz_pdesc *d, double value);

// Physical upper bound of the dz_params field at offset `off`, +inf when it
// has none: tail depth 0.2 m, m2/m1 2.5 (a slender body's sway added mass is
// at most its displaced mass again), J3/m1 0.01 m^2 (a body up to about 30 cm),
// tail length 0.2 m.
double dz_param_upper(size_t off);

#define DZ_MAXP 12

typedef struct dz_fit_result {
    int np;
    int n_nuis;          // per-trial nuisance parameters fitted alongside
    int n_prior;         // of them, with a measured prior (a row each beside the positions; not in rss, nobs)
    double prior_chi2;   // sum over the prior rows of ((value - measured) / SE of the measurement)^2 at the solution
    double value[DZ_MAXP], se[DZ_MAXP], vif[DZ_MAXP];
    double rss;          // m^2
    size_t nobs;         // residuals
    double rho1, n_eff;
    int iterations;
    bool converged;      // ended by the decrement test (trajfit_lsq.c), not at a cap or stalled
    bool at_cap;         // not converged, and ended at its iteration cap
    double decrement;    // the Gauss-Newton decrement at the solution (RSS decrease in residual variances)
    int held_at_bound;   // coordinates (globals, nuisances) the decrement test held on a bound their step would cross (trajfit_lsq.c)
    int status;
    double jtj[DZ_MAXP * DZ_MAXP]; // J^T J at the solution, in the scaled coordinates x (np x np)
    double s2;           // residual variance behind the SEs (m^2, inflated by nobs / n_eff)
} dz_fit_result;

// The robot that p describes under the model variant mo: robot with p's
// coefficients where mo's drag and lift laws read them (dz_robot_coefs), and
// for a robot of unknown mass its fitted mass ratios and tail length (the
// surge mass m1 kept; body and added inertia in the robot's proportion).
tb_robot dz_robot_with(const tb_robot *robot, const tb_model_opts *mo, const dz_params *p);

// The robot's coefficients that discovery fits as C_D, K_D, C_Lbeta under
// the variant mo: cd, kd, cl_beta (constant drag, lift (20)); under adapted
// drag (29)-(30) C'_D0 and K'_D0 (the slopes stay the robot's), under lift
// (31) C'_Lb and the drag identified with it.
void dz_robot_coefs(const tb_robot *rb, const tb_model_opts *mo, double *cd, double *kd, double *cl);
// Sets them.
void dz_robot_set_coefs(tb_robot *rb, const tb_model_opts *mo, double cd, double kd, double cl);

// Fits the parameters `d` (np of them, may be 0 when nuisances are fitted)
// on the trials `idx` (nidx), starting from and updating *p; with p->nu set,
// also each trial's nuisances in fit_nu (block-sparse Jacobian: by
// sensitivities one solve per trial, by forward differences one extra
// simulation per trial and nuisance kind; c->jac_fd chooses). SEs use
// s^2 = RSS/(nobs - np - n_nuis - 3 nidx) inflated by nobs / n_eff. With
// np 0 (the nuisances alone, the model fixed) the problem is separable and
// each trial is fitted on its own, the trials on the campaign's threads;
// max_iter then bounds each trial's fit, and r pools the trials'.
int dz_fit(dz_campaign *c, const int *idx, int nidx, dz_params *p, int np, const dz_pdesc *d, int max_iter,
           dz_fit_result *r);

// The fit r, which dz_fit ended at p without converging, fitted on from p
// for at most more_iter iterations: r is then the continuation's (its
// iterations the two fits' together), and c->conv counts the two as the
// one fit they are.
int dz_fit_more(dz_campaign *c, const int *idx, int nidx, dz_params *p, int np, const dz_pdesc *d, int more_iter,
                dz_fit_result *r);

// The fit's Jacobian at p (rows: the position residuals, then the prior
// rows; columns: the np parameters d, then the fitted nuisances, in dz_fit's
// scaled coordinates) by sensitivities (fd_step 0) or by forward
// differences of step fd_step; *J is allocated (the caller frees it).
tb_status dz_fit_jacobian(dz_campaign *c, const int *idx, int nidx, const dz_params *p, int np, const dz_pdesc *d,
                          double fd_step, gsl_matrix **J);

// Whether a fit agrees with the measured starts it had as priors: their
// chi^2 (at the priors' widened sigmas, if c widened them) within 3 SD of
// its expectation (n_prior + 3 sqrt(2 n_prior)); true without priors.
bool dz_priors_agree(const dz_campaign *c, const dz_fit_result *r);

// Multi-start of the periodic phase nuisance: for every trial of idx that
// fits its phase, nstart phases spread over the circle are evaluated under
// p (other nuisances as they are); from the nrefine best of each trial, its
// nuisances are refined with the model held fixed (a few LM iterations:
// a start near the right phase is not judged by its misfit with initial
// velocities that suited another), and the best are kept in p->nu (with
// nrefine 0, the best raw phase). c->tr[].phase_alt_dchi2 says how close
// the best other mode (a phase more than 45 deg away) came.
int dz_scan_phases(dz_campaign *c, const int *idx, int nidx, dz_params *p, int nstart, int nrefine);

// The multi-start discovery uses, for the base model and again after each
// step of the extension: phases spread over the circle, and the best few of
// each trial refined.
#define DZ_PHASE_STARTS 8
#define DZ_PHASE_REFINE 3

// Number of nuisances fitted on the trials idx under p (0 when p->nu is NULL).
int dz_count_nuis(const dz_campaign *c, const int *idx, int nidx, const dz_params *p);

// Evaluates p on the trials idx: total squared 2-D error, sample count, and
// lag-1 autocorrelation of the residuals. Returns a tb_status; a trial the
// integrator gives up on scores the failed simulation's penalty and is not an
// error (TB_ERR_SOLVER is not returned).
int dz_score(dz_campaign *c, const int *idx, int nidx, const dz_params *p, double *ss, size_t *nsamp, double *rho1);

// Starts for a time base's fit on the trials idx. A window recorded late
// after its recorded phase's t_start gives the cost in the scale a valley
// every 1/(f lead), and a fit from one start stays in the nearest. Where
// half of (lo, hi) spans more than one, the
// cost of p with each scale of a grid over (lo, hi), a twelfth of a cycle
// apart, everything else held, gives the grid's local minima: the lowest
// max_starts of them (at most DZ_TIMEBASE_STARTS_MAX) go to starts, lowest
// first (*nstarts; 0 with one valley, nothing scanned). Held at p's other
// values the minima's order is only a guide (on a scorecard campaign the
// truth's valley was the second lowest): the caller fits a few iterations
// from each. *npoints: the grid's size. Returns a tb_status.
#define DZ_TIMEBASE_SCAN_MAX 400
#define DZ_TIMEBASE_STARTS_MAX 8
#define DZ_TIMEBASE_STARTS 8     // valleys a fit tries
#define DZ_TIMEBASE_START_ITER 5 // iterations from each
int dz_timebase_scan(dz_campaign *c, const int *idx, int nidx, double lo, double hi, const dz_params *p, double *starts,
                     int max_starts, int *nstarts, int *npoints);

// Effective sample size from lag-1 autocorrelation (AR(1)): n (1 - rho)/(1 + rho).
double dz_n_eff(size_t n, double rho1, int k);

#endif
