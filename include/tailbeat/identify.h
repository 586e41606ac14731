/// \file identify.h
/// Parameter identification (paper Secs 3.2, 4.1, 4.2): the linear
/// least-squares fit of the adaptation law (29)-(30), the per-pattern fits of
/// C_D, C_Lbeta, K_D to steady turning, and a general nonlinear least-squares
/// fit (GSL gsl_multifit_nlinear) of any subset of robot and effect
/// parameters to steady-turning summaries and whole trajectories.
#ifndef TAILBEAT_IDENTIFY_H
#define TAILBEAT_IDENTIFY_H

#include <stdbool.h>
#include <stddef.h>

#include "tailbeat/campaign.h"
#include "tailbeat/model.h"
#include "tailbeat/robot.h"
#include "tailbeat/steady.h"
#include "tailbeat/traj.h"

#ifdef __cplusplus
extern "C" {
#endif

#define TB_FIT_MAX_PARAM 12
#define TB_FIT_MAX_THREADS 16

// ---------------------------------------------------------------------------
// Parameters by name

/// Address of the parameter `name` inside `robot` or `fx`, or NULL when the
/// name is unknown. Robot parameters are named "section.key" as in the robot
/// INI file ("hydro.cd", "hydro.cl_beta", "hydro.kd", "adapt.cd0",
/// "bias_lift.cl_bias", "bias_lift.cd", "body.mass", ...); effect parameters
/// "effect.NAME" with NAME one of current_vx, current_vy (m/s), servo_tau (s),
/// bias_offset (rad), aoa_cd1 (1/rad^2), aoa_kd1 (kg m^2/rad), linear_drag
/// (N s/m), flex_gain, flex_lag (rad), timebase.
double *tb_param_ref(const char *name, tb_robot *robot, tb_effects *fx);

/// The known parameter names, NULL-terminated.
const char *const *tb_param_names(void);

// ---------------------------------------------------------------------------
// Sec 4.1: the adaptation law (29)-(30) from per-bias coefficients

/// One row of a per-bias coefficient table (paper's Table 2).
typedef struct tb_adapt_row {
    double bias_deg;   ///< tail-beat bias alpha_0, deg
    double cd;         ///< C_D identified at that bias
    double kd_kgm2;    ///< K_D identified at that bias, kg m^2
} tb_adapt_row;

/// The law C_D = cd0 + cd1 a0^2 (29), K_D = kd0 + kd1 |a0| (30), a0 in rad.
typedef struct tb_adapt_law {
    double cd0, cd1;            ///< C'_D0, C'_D1 (1/rad^2)
    double kd0_kgm2, kd1_kgm2;  ///< K'_D0 (kg m^2), K'_D1 (kg m^2/rad)
    double cd0_se, cd1_se, kd0_se_kgm2, kd1_se_kgm2; ///< standard errors (NaN with 2 rows)
    double cd_rms, kd_rms_kgm2; ///< RMS residual of each fit
    double cd_corr, kd_corr;    ///< correlation of the two estimates in each fit
    int n;                      ///< rows used
} tb_adapt_law;

/// Fits (29)-(30) by ordinary linear least squares. Needs at least two
/// distinct |bias| values; rows must be finite.
tb_status tb_adapt_fit(const tb_adapt_row *rows, size_t n, tb_adapt_law *out);

/// Reads a table with columns bias_deg, cd, kd (other columns are an error).
/// `*rows` is allocated (free()); errors name the file and line.
tb_status tb_adapt_table_read(const char *path, tb_adapt_row **rows, size_t *n);

// ---------------------------------------------------------------------------
// Targets of a fit

/// A measured steady-turning pattern. A NaN field is not fitted.
typedef struct tb_target_steady {
    tb_pattern pat;
    double radius_m, radius_sd_m;   ///< SDs are used with TB_WEIGHT_SD
    double period_s, period_sd_s;
    double beta0_rad;               ///< cycle-averaged |beta| (28)
    double speed_mps;               ///< mean speed (straight swimming)
} tb_target_steady;

/// Builds a target from a summary row (radius, period, beta0, and speed when
/// the row swims straight).
tb_target_steady tb_target_from_summary(const tb_summary_row *row);

/// A measured trajectory: the model is started at the first sample at or
/// after t_start_s (time of the first tail beat) from the measured state when
/// the trajectory has psi (and u, v, r), else from rest and then placed by a
/// rigid least-squares registration (rotation + translation) of the model
/// path onto the measured path over the window (unknown initial pose).
/// How a model path is placed on a measured one without a measured heading.
typedef enum tb_align {
    TB_ALIGN_PATH,   ///< rigid least-squares registration over the window (default)
    TB_ALIGN_START   ///< start on the measured start (mean of the samples up to the first
                     ///< tail beat), heading from the chord to where the path is 10 cm away
} tb_align;

typedef struct tb_target_traj {
    const tb_traj *traj;            ///< borrowed
    tb_pattern pat;
    double t_start_s;               ///< first tail beat, in the trajectory's time
    double t_end_s;                 ///< last time used; NaN: the end
    tb_align align;                 ///< without psi (default TB_ALIGN_PATH)
} tb_target_traj;

/// Trajectory targets read from a manifest's trials.
typedef struct tb_traj_targets {
    size_t n;                  ///< targets
    tb_traj *traj;             ///< the trajectories read (owned)
    tb_target_traj *target;    ///< one per trajectory (borrowing traj[i]): the trial's pattern and
                               ///< phase, from its t_start, TB_ALIGN_PATH
    int nskip;                 ///< trials that could not be used
    char **skipped;            ///< why, one per skipped trial ("ID: video source: ..." or the read error)
} tb_traj_targets;

/// Reads the trajectory of every trial of `m` as a target. A trial with a
/// video source or a trajectory that cannot be read is skipped and listed in
/// out->skipped (never dropped silently); only running out of memory is an
/// error. out needs tb_traj_targets_free() afterwards, whatever the result.
tb_status tb_traj_targets_read(const tb_manifest *m, tb_traj_targets *out);
void tb_traj_targets_free(tb_traj_targets *t);

// ---------------------------------------------------------------------------
// General nonlinear least squares

typedef enum tb_weight {
    TB_WEIGHT_RELATIVE, ///< steady residuals relative to the measured value (default)
    TB_WEIGHT_SD        ///< steady residuals divided by the measured SD (SD must be > 0)
} tb_weight;

/// Fit options; start from tb_fit_opts_default().
typedef struct tb_fit_opts {
    int nparam;                          ///< parameters to fit (1..TB_FIT_MAX_PARAM)
    const char *param[TB_FIT_MAX_PARAM]; ///< names (tb_param_ref)
    double lo[TB_FIT_MAX_PARAM];         ///< lower bounds (NaN: none; default 0 for coefficients)
    double hi[TB_FIT_MAX_PARAM];         ///< upper bounds (NaN: none)
    tb_model_opts model;                 ///< model variant for every target
    tb_weight weight;
    double pos_sd_m;                     ///< trajectory position residual scale (default 0.01 m)
    int starts;                          ///< starting points (default 1: the robot's values)
    double spread;                       ///< extra starts: factors exp(+-spread) on each parameter (default 0.7)
    unsigned long seed;                  ///< for the extra starts
    int max_iter;                        ///< per start (default 60)
    double rtol;                         ///< steady/trajectory integrator tolerance (default 1e-9)
    bool quiet;                          ///< no progress on stderr (default true)
    bool jacobian_fd;                    ///< trajectory rows' Jacobian by forward differences of whole
                                         ///< simulations (default false: CVODES forward sensitivities)
    int threads;                         ///< threads for the trajectory targets (default 2, at most
                                         ///< TB_FIT_MAX_THREADS; the result does not depend on them)
} tb_fit_opts;

tb_fit_opts tb_fit_opts_default(void);

/// Sets param[i] = name and the default bounds for it (lower bound 0 for
/// drag, lift, mass and time constants; none for currents and offsets).
/// Returns TB_ERR_INPUT for an unknown name or a full list.
tb_status tb_fit_opts_add(tb_fit_opts *o, const char *name);

/// Result of a fit.
typedef struct tb_fit_result {
    int nparam;
    double value[TB_FIT_MAX_PARAM];      ///< estimates
    double se[TB_FIT_MAX_PARAM];         ///< standard errors (NaN when dof = 0)
    double corr[TB_FIT_MAX_PARAM][TB_FIT_MAX_PARAM]; ///< correlation matrix
    double start_value[TB_FIT_MAX_PARAM]; ///< the starting point that won
    int nres;                            ///< residuals
    int dof;                             ///< nres - nparam
    double cost;                         ///< 1/2 sum of squared weighted residuals
    double rms;                          ///< RMS weighted residual
    double rms_radius_rel, rms_period_rel, rms_beta0_rel; ///< steady targets (NaN when none)
    double rms_pos_m;                    ///< trajectory targets: RMS position error (NaN when none)
    double fit_pct;                      ///< NRMSE fit 100 (1 - |y - yhat| / |y - mean y|) over the
                                         ///< trajectory positions, or over radius and period together
                                         ///< when there are 2+ steady patterns (NaN when undefined)
    int iterations;                      ///< of the winning start
    int start;                           ///< index of the winning start
    int starts_ok;                       ///< starts that converged
    bool converged;
    char message[256];                   ///< GSL's stopping reason / warnings
    const char *jacobian;                ///< how the Jacobian was had (static text)
    long jacobian_sims;                  ///< trajectory simulations for Jacobians (a sensitivity solve counts as one)
    int jacobian_fallbacks;              ///< sensitivity solves that failed (forward differences instead)
} tb_fit_result;

/// Fits opts->param to the targets starting from `robot` (and opts->model.fx).
/// `fitted` (may be NULL) receives the robot with the estimates; the fitted
/// effect parameters are in res->value. At least as many residuals as
/// parameters are needed.
tb_status tb_fit(const tb_robot *robot, const tb_fit_opts *opts, const tb_target_steady *steady, size_t nsteady,
                 const tb_target_traj *traj, size_t ntraj, tb_fit_result *res, tb_robot *fitted);

/// Simulates one trajectory target with `robot`/`mopts` and writes the model
/// positions at the measured sample times (NaN where the sample is missing
/// or outside the window) into xs, ys (traj->n each). `rtol` <= 0: 1e-8.
tb_status tb_predict_traj(const tb_robot *robot, const tb_model_opts *mopts, const tb_target_traj *t, double rtol,
                          double *xs, double *ys);

// ---------------------------------------------------------------------------
// The paper's procedure

/// Sec 3.2 (lift TB_LIFT_BETA: hydro.cd, hydro.cl_beta, hydro.kd) or the first
/// step of Sec 4.2 (TB_LIFT_BIAS: bias_lift.cd, bias_lift.cl_bias,
/// bias_lift.kd): fits the three coefficients to one pattern's radius, period
/// and, when measured, beta0 (without beta0 the lift coefficient is kept
/// and only C_D and K_D are fitted). `out` receives the robot.
tb_status tb_identify_reference(const tb_robot *robot, tb_lift_law lift, const tb_target_steady *ref,
                                tb_fit_result *res, tb_robot *out);

/// Sec 4.1 (TB_LIFT_BETA) or its repetition of Sec 4.2 (TB_LIFT_BIAS): with the
/// lift coefficient of `robot` fixed, fits C_D and K_D at each target (one per
/// bias) from radius and period, writes the table (n rows) and fits the law.
/// `out` receives the robot with the law in [adapt] (lift beta) or in
/// [bias_lift] cd0..kd1 (lift bias). Targets that fail are an error naming
/// the bias.
tb_status tb_identify_adapt(const tb_robot *robot, tb_lift_law lift, const tb_target_steady *t, size_t n,
                            tb_adapt_row *table, tb_adapt_law *law, tb_robot *out);

#define TB_PAPER_MAX_BIAS 32

/// Which part of the paper's procedure tb_identify_paper() runs.
typedef enum tb_paper_step {
    TB_PAPER_ALL,       ///< the reference fit with both lifts, then both per-bias tables and laws (default)
    TB_PAPER_REFERENCE, ///< the reference fit only, with opts->lift (Sec 3.2, or the first step of Sec 4.2)
    TB_PAPER_TABLE      ///< the per-bias table and its law only, with opts->lift (Sec 4.1 or 4.2)
} tb_paper_step;

/// Options of tb_identify_paper(); start from tb_paper_opts_default().
typedef struct tb_paper_opts {
    tb_paper_step step;
    tb_lift_law lift;                       ///< for TB_PAPER_REFERENCE and TB_PAPER_TABLE (default lift beta)
    bool have_pattern;                      ///< pattern[] gives the reference pattern
    double pattern[3];                      ///< bias (deg), amplitude (deg), frequency (Hz); default: the
                                            ///< pattern shared by the sweeps
    int nbias;                              ///< biases for the tables (0: every bias of the bias sweep)
    double biases_deg[TB_PAPER_MAX_BIAS];
} tb_paper_opts;

tb_paper_opts tb_paper_opts_default(void);

/// What tb_identify_paper() fitted. A has_ flag says whether its part ran.
typedef struct tb_paper_result {
    double ref_bias_deg, ref_amp_deg, ref_freq_hz; ///< the reference pattern
    bool beta0_measured;                    ///< its summary row has beta0 (else the lift coefficient is kept)
    bool has_fit_beta, has_fit_bias;        ///< reference fits with lift (20) and lift (31)
    tb_fit_result fit_beta, fit_bias;
    const char *param_beta[3], *param_bias[3]; ///< names of their parameters, in order (static text)
    bool has_law_beta, has_law_bias;        ///< per-bias tables and laws with lift (20) and (31)
    int n;                                  ///< rows in each table
    tb_adapt_row table_beta[TB_PAPER_MAX_BIAS], table_bias[TB_PAPER_MAX_BIAS];
    tb_adapt_law law_beta, law_bias;
    tb_robot robot;                         ///< the identified robot
} tb_paper_result;

/// The paper's procedure on a measured summary: the reference pattern's fit
/// (tb_identify_reference), with lift (20) (Sec 3.2) and then lift (31) (the
/// first step of Sec 4.2), and the per-bias fits and laws on the bias sweep
/// (tb_identify_adapt) with each lift in turn, starting from `robot`; or one
/// part of it (opts->step). Errors name the pattern or bias that is missing.
tb_status tb_identify_paper(const tb_robot *robot, const tb_summary *s, const tb_paper_opts *opts,
                            tb_paper_result *res);

#ifdef __cplusplus
}
#endif
#endif
