/// \file discover.h
/// Model discovery: where and how the paper's model disagrees with a
/// campaign of measured trajectories, which physical effect explains it, its
/// fitted parameters, and the gain on trials the fit never saw. The listed
/// effects are in effect.h, subsets and step names in subset.h, the
/// synthetic campaigns that test discovery in synth.h.
///
/// Procedure (tb_discover): every trial is simulated from its t_start with its
/// commanded pattern, from rest, or (a track that begins at t_start: the robot
/// already swimming) from its measured or estimated body velocities, which are
/// then fitted per trial, as is the tail-beat phase when the manifest gives
/// none (per-trial nuisances, counted in k, never effects); samples that jump
/// away from their neighbours (tracking glitches) are discounted first; each
/// simulated track is aligned to the measured
/// one by the rigid motion (start position and heading) that fits it best, in
/// closed form; the base model's coefficients C_D, K_D, C_Lbeta and then, in
/// turn, each effect's parameters together with them are fitted to the
/// training trials' positions with GSL nonlinear least squares
/// (gsl_multifit_nlinear, trust-region Levenberg-Marquardt). Candidates are
/// scored by AICc, BIC and a nested-model F test whose sample size is the
/// effective number of independent residuals (lag-1 autocorrelation), and by
/// the RMS position error on held-out trials.
#ifndef TAILBEAT_DISCOVER_H
#define TAILBEAT_DISCOVER_H

#include <stdbool.h>
#include <stddef.h>
#include <stdio.h>

#include "tailbeat/campaign.h"
#include "tailbeat/effect.h"
#include "tailbeat/model.h"
#include "tailbeat/robot.h"
#include "tailbeat/status.h"
#include "tailbeat/subset.h"

#ifdef __cplusplus
extern "C" {
#endif

#define TB_MAX_STEPS 6       ///< steps of the extended model at most (--max-steps up to this)
#define TB_MAX_CONF 8        ///< members of a step's model confidence set at most
#define TB_DEFAULT_STEPS 4   ///< steps by default: 6 steps cost about twice the time of 4
#define TB_MAX_SUBSETS 8     ///< declared subsets checked for the leading cause at most
#define TB_DISCOVER_MAX_TERMS 128  ///< open-library terms a discovery screens at most
#define TB_BASE_NPARAMS 4  ///< C_D, K_D (kg m^2), C_Lbeta (1/rad), tail depth d (m)

/// How the held-out trials are chosen.
typedef enum tb_holdout_mode {
    TB_HOLDOUT_REP,      ///< the last repetition of every pattern with two or more (default)
    TB_HOLDOUT_PATTERN,  ///< leave one pattern out: one refit per pattern, errors pooled
    TB_HOLDOUT_SPLIT     ///< the trials or groups listed in `split`
} tb_holdout_mode;

/// Options; start from tb_discover_opts_default().
typedef struct tb_discover_opts {
    tb_robot robot;            ///< robot; the coefficients its model variant reads (cd, kd, cl_beta by default) are
                               ///< the starting base coefficients
    /// The model variant of every simulation: drag law, lift law, body motion (default
    /// tb_model_opts_default(); its fx and servo_periodic are discovery's own). With adapted drag (29)-(30) the
    /// fitted C_D and K_D are the law's C'_D0 and K'_D0 (its slopes the robot's); with lift (31), C_Lbeta is C'_Lb
    /// and C_D, K_D the robot's [bias_lift] ones.
    tb_model_opts model;
    bool fit_base;             ///< fit C_D, K_D, C_Lbeta (default true)
    bool fit_tail_depth;       ///< also fit the tail depth d, i.e. the tail's virtual mass pi/4 rho d^2, for a robot
                               ///< whose masses are not known (default false)
    bool unknown_robot;        ///< a robot of unknown mass: fit C_D, K_D, C_Lbeta, the tail's depth and length, the
                               ///< sway/surge mass ratio and yaw inertia per mass within physical bounds, analyse
                               ///< their identifiability and fix the undetermined at the paper's values (default
                               ///< false; set by a manifest marked `# robot: unknown`)
    tb_holdout_mode holdout;
    char split[2048];          ///< TB_HOLDOUT_SPLIT: comma-separated trial ids or group names
    double alpha;              ///< family-wise significance level over the candidates (default 0.01)
    double min_gain_pct;       ///< held-out RMS reduction needed to name an effect (default 1 %)
    bool forecast_decides;     ///< the held-out test of trials that start in motion reads their forecast (default
                               ///< false: the whole-trial refit, the forecast reported beside it; --decide)
    double forecast_from_s;    ///< the forecast score's first part (s; 0, the default: two tail beats
                               ///< of the median frequency, at most half the median trial)
    double daicc_indist;       ///< candidates within this AICc of the best are indistinguishable (default 6)
    double vif_max;            ///< variance inflation above which a parameter is not identifiable (default 1e3)
    int threads;               ///< worker threads for simulations (default 2)
    int max_iter;              ///< Levenberg-Marquardt iterations per fit (default 40)
    double rtol;               ///< integrator relative tolerance (default 1e-6: micrometres over a trial)
    double fixed_step_s;       ///< every simulation in fixed steps of at most this (s; 0.035 is within about
                               ///< 10 um over a 20 s trial; 0, the default: adaptive at rtol), tb_integrator_set_fixed_step
    bool jacobian_fd;          ///< fit Jacobians by forward differences of whole simulations (default false: CVODES
                               ///< forward sensitivities, one solve per trial)
    double max_duration_s;     ///< use at most this much of each trial after t_start (default 60 s)
    unsigned effects_mask;     ///< candidates to try (bit 1<<id; default all)
    bool reverse_order;        ///< try the listed effects, the library's terms and the laws in reverse order
                               ///< (a check that the answer does not depend on the order; default false)
    bool verbose;              ///< progress on stderr
    char plot_dir[1024];       ///< when set, SVG plots of the residual analysis go here (created)
    int max_steps;             ///< extension steps at most (default TB_DEFAULT_STEPS, up to TB_MAX_STEPS; 1: the leading effect only)
    bool stability;            ///< repeat the selection on resamples for each step's stability (default true)
    bool progress;             ///< a progress line on stderr (step, candidate, time elapsed and left; default false,
                               ///< the CLI sets it on a terminal)
    char subset[256];          ///< only the trials matching KEY=V1,V2,... (see tb_subset_parse; "" = all)
    int n_check_subsets;       ///< name the leading cause on each of these subsets too (leading_by_subset)
    char check_subset[TB_MAX_SUBSETS][256];
    int nterms;                ///< open-library terms to screen (0: the full library, tb_term_library)
    tb_term terms[TB_DISCOVER_MAX_TERMS]; ///< them (tb_term_library_spec; coefficients unused)
    /// A step to fit on the side ("" = none): a listed effect or EQ:TERM, fitted alone on the base model as a
    /// candidate of the leading step, competing with nothing (tb_discovery.probe). A declared subset gets the
    /// whole set's leading step here: how far the subset is from naming it.
    char probe[64];
    bool laws;                 ///< offer coefficient laws as candidate steps (default true; --no-laws)
    int one_law;               ///< with laws: the only step offered besides the listed effects of effects_mask, no
                               ///< term: the law coef * TB_LAW_NFACTOR + factor (tb_law_coef, tb_law_factor); -1, the
                               ///< default: the term library and every law
    bool per_pattern;          ///< fit the base coefficients pattern by pattern too (tb_discovery.per_pattern; default
                               ///< true; a declared subset's own discovery does not)
    /// With the base held (fit_base false), the coefficients (C_D, K_D, C_Lbeta, the tail depth) a law may still
    /// take, its c0 fitted with its slope: a declared subset of an unknown robot gets those the whole set's
    /// identification determines (default none; an unknown robot's own run takes its identification's).
    bool law_held[TB_LAW_NCOEF];
} tb_discover_opts;

tb_discover_opts tb_discover_opts_default(void);

/// One fitted model (the base model or base + one effect) and its scores.
typedef struct tb_candidate {
    tb_effect_id effect;
    bool fitted;               ///< false when skipped (see reason)
    bool identifiable;         ///< the campaign can reveal this effect
    bool physical;             ///< its fitted parameters lie inside the effect's physical range (docs/formats.md),
                               ///< not on its edge; an effect outside it is not named (reason says why)
    char reason[320];          ///< why not identifiable / why not fitted ("" otherwise)
    int np;                    ///< effect parameters
    double params[TB_EFFECT_MAX_PARAMS], params_se[TB_EFFECT_MAX_PARAMS];
    double base[TB_BASE_NPARAMS], base_se[TB_BASE_NPARAMS]; ///< C_D, K_D, C_Lbeta, d fitted with it (SE 0: held fixed)
    double vif[TB_EFFECT_MAX_PARAMS]; ///< variance inflation of each effect parameter
    double rss_m2;             ///< training residual sum of squares (m^2)
    double rms_m;              ///< training RMS position error per coordinate (m)
    double rho1;               ///< lag-1 autocorrelation of the residuals
    double n_eff;              ///< effective number of independent residuals
    int k;                     ///< fitted parameters (model + 3 pose per training trial)
    double aicc, bic;          ///< with the common effective sample size
    double f_stat, p_value;    ///< nested F test against the base model (NaN for the base)
    double lr_p_value;         ///< likelihood-ratio (chi-square) p-value, same n_eff
    double heldout_rms_m;      ///< RMS position error (2-D distance) on held-out trials: the score that decides
                               ///< (docs/discovery.md "Which score decides")
    double reduction_pct;      ///< held-out reduction against the base model
    double refit_rms_m;        ///< held-out RMS with each trial's nuisances and pose fitted on the whole trial
    double forecast_rms_m;     ///< held-out RMS after the first part, nuisances and pose fitted on it alone
    bool significant, improves;
    int iterations;
    bool converged;            ///< its training fit ended by its convergence test (docs/formats.md "Convergence")
    bool at_cap;               ///< not converged: it stopped at its iteration cap
    double decrement;          ///< that fit's Gauss-Newton decrement at its end (NaN: no fit ran)
} tb_candidate;

/// Residual figures of one trial under the base model (and the chosen effect).
typedef struct tb_trial_residual {
    int trial;                 ///< index into the manifest
    bool heldout;
    size_t n;                  ///< samples used
    double duration_s;
    double rms_base_m, rms_best_m;      ///< RMS 2-D position error after aligning the pose
    double heading_rms_base_rad;        ///< NaN when heading was not measured
    double radius_meas_m, radius_model_m; ///< circle through the second half (NaN: straight or < 1/4 turn)
    double period_meas_s, period_model_s; ///< 2 pi / mean turn rate about that centre
    double drift_meas_x_mps, drift_meas_y_mps; ///< orbit-centre drift (pool frame)
    double drift_model_x_mps, drift_model_y_mps;
    double resid_drift_x_mps, resid_drift_y_mps; ///< slope of the base model's position residual (pool frame)
    double dist_meas_m, dist_model_m;   ///< path length of the cycle-averaged track
    double turn_meas_rad, turn_model_rad; ///< net heading change of the cycle-averaged track
    /// Per-trial nuisances under the chosen model (never counted as effects).
    bool phase_fitted;                  ///< the manifest gave no phase: fitted (else the manifest's)
    double phase_deg, phase_se_deg;     ///< command phase at t_start and its SE (0 when given)
    bool phase_identifiable;            ///< given, or fitted with an SE below 30 deg and no other phase fitting
                                        ///< nearly as well (phase_alt_dchi2 above 4)
    double phase_alt_dchi2;             ///< the phase multi-start: chi^2 of the best other mode (more than 45 deg
                                        ///< away) less the best's; inf when every start led to one mode
    char start[32];                     ///< initial state: "rest", "rest (velocities fitted)", "measured" or "estimated" (then fitted)
    double u0_mps, v0_mps, r0_radps;    ///< water-relative body velocities at t_start used by the model
                                        ///< (m/s, m/s, rad/s per true second)
    /// A measured start (start "measured"): the file's u, v, r and heading at t_start, each a local
    /// quadratic over the first quarter beat with its SE, which is the prior's sigma on the fitted u0,
    /// v0, r0 (over ground, per recorded second, as the columns); and the per-sample scatter of each
    /// column about its smooth course, from which the SEs follow. All 0 for other starts.
    bool start_prior;                   ///< u0, v0, r0 fitted with the measurement as a prior
    double meas_uvr0[3], meas_uvr0_se[3]; ///< m/s, m/s, rad/s
    double meas_psi0_rad, meas_psi0_se_rad;
    double meas_sd_uvr[3], meas_sd_psi_rad; ///< per-sample scatter of the columns u, v (m/s), r (rad/s), psi
    int discounted;                     ///< samples rejected as tracking glitches
    /// The extended model's initial state of this trial, as tailbeat sim --from takes it: pool position (m)
    /// and heading (rad) at t_start from the rigid alignment that fits the track best, and body velocities
    /// over the ground (m/s, m/s, rad/s). tailbeat sim --model FILE --from these --phase-deg phase_deg
    /// reproduces the fitted track (in true time: recorded time times a timebase's scale). NaN: unknown.
    double sim_from[6];
    /// The file's time (s) of sim_from and of the simulation's start: t_start, or the first sample of a
    /// trial recorded in motion from well after t_start (simulated from there, its phase_deg the phase there).
    double sim_from_t_s;
} tb_trial_residual;

/// The data-driven yardstick beside the physics: an EDMD (Koopman with
/// inputs) model trained on the same training trials and scored by the same
/// held-out metric, predicting open-loop from each trial's first sample.
typedef struct tb_yardstick {
    bool fitted;
    double heldout_rms_m, train_rms_m; ///< RMS 2-D error after the rigid pose alignment (m)
    double forecast_rms_m;     ///< held-out RMS after the forecast's first part, the pose aligned on it (m)
    int lifted_states, ninputs;
    int diverged;              ///< held-out predictions that diverged (held at their last sane velocity)
    char description[600];
} tb_yardstick;

#define TB_IDENT_MAXP 10

/// One base parameter of a robot of unknown mass, and what the data say of it.
typedef struct tb_ident_param {
    char name[24];             ///< cd, kd, cl_beta, tail_depth, m2_m1, j3_m1, tail_length
    double value, se;          ///< fitted value (or the paper's, when fixed) and its SE (0: fixed)
    double paper;              ///< the paper's robot (Table 1)
    double rel_se;             ///< relative SE from the Fisher information of the full fit
    double rel_se_refit;       ///< relative SE after the refit with the undetermined fixed (se / value; NaN: no refit)
    bool determined;           ///< rel_se < 50 % once the undetermined ones are fixed
    bool at_bound;             ///< the fit ended on a physical bound (its SE then understates the doubt)
    char treatment[16];        ///< "fitted" or "fixed" (at the paper's value)
} tb_ident_param;

/// Identifiability of the base model's physical parameters (unknown robot).
typedef struct tb_identifiability {
    bool done;                 ///< the unknown-robot identification ran
    int np;
    tb_ident_param p[TB_IDENT_MAXP];
    double sv[TB_IDENT_MAXP];  ///< singular values of the Fisher information in relative units, largest first
    double weakest[TB_IDENT_MAXP]; ///< singular vector of the smallest singular value (relative units)
    char summary[1024];
    int nstarts;               ///< starts of the identification (the paper's robot, then variations)
    int start_taken;           ///< the one taken (lowest RSS)
    double start_rss[4];       ///< each start's RSS at the end of its fits (m^2)
} tb_identifiability;

/// Kind of an extension step.
typedef enum tb_step_kind {
    TB_STEP_EFFECT,            ///< a listed effect
    TB_STEP_TERM,              ///< a term of the open library
    TB_STEP_LAW                ///< a base coefficient made a law in a pattern factor (coefficient = c0 + c1 g)
} tb_step_kind;

/// A member of a step's model confidence set (tb_ext_step.conf; the leading step's also tb_discovery.conf).
typedef struct tb_conf_member {
    char name[48];         ///< "current", "sway:v*abs(v)", "cd~amp"
    char kind[8];          ///< "effect", "term" or "law"
    double daicc;          ///< AICc above the set's best
    double weight;         ///< Akaike weight within the set, exp(-daicc/2) normalised
    double heldout_rms_m;  ///< held-out RMS with the step
    double p_value;        ///< its nested test against the model before the step
    bool taken;            ///< the step discovery took
} tb_conf_member;

/// One step of the extended model (docs/formats.md "Extension of the model").
typedef struct tb_ext_step {
    tb_step_kind kind;
    tb_effect_id effect;       ///< TB_STEP_EFFECT: the effect
    char equation[8];          ///< TB_STEP_TERM: "surge", "sway" or "yaw"
    char term[64];             ///< TB_STEP_TERM: the term as formats.md writes it ("v*abs(v)")
    char meaning[256];         ///< TB_STEP_TERM: what the term is physically; TB_STEP_LAW: what the law says
    char coefficient[16];      ///< TB_STEP_LAW: "cd", "kd", "cl_beta" or "tail_depth"
    char factor[16];           ///< TB_STEP_LAW: "abs(bias)", "bias^2", "amp", "amp^2" or "freq" (rad or Hz)
    int np;
    double params[TB_EFFECT_MAX_PARAMS], params_se[TB_EFFECT_MAX_PARAMS]; ///< in the final extended model
    double p_value;            ///< nested F test when the step was added, against the model before it
    double heldout_rms_m;      ///< held-out RMS error of the model up to this step
    double reduction_pct;      ///< cumulative held-out reduction against the base model
    double refit_rms_m;        ///< held-out RMS, each trial's nuisances and pose fitted on the whole trial
    double forecast_rms_m;     ///< held-out RMS after the forecast's first part (docs/formats.md "Forecast score")
    double stability;          ///< fraction of resamples that select this step (NaN: none could be made)
    int iterations;            ///< the fit of the model up to this step, when the step was added
    bool converged;            ///< that fit ended by its convergence test
    double decrement;          ///< its Gauss-Newton decrement at its end (NaN: not known)
    /// Its parameters in the model up to this step, as it was added (params
    /// are in the final model, which the later steps move).
    double params_at_step[TB_EFFECT_MAX_PARAMS], params_at_step_se[TB_EFFECT_MAX_PARAMS];
    /// A robot of unknown mass, whose later fits hold the identified body:
    /// params_se and params_at_step_se count the body's uncertainty (the
    /// joint information of the model's parameters, the coefficients the
    /// identification determined and the nuisances); these are the SEs
    /// with the body taken as exact, as the fits report them.
    bool se_with_body;
    double params_se_given_body[TB_EFFECT_MAX_PARAMS], params_at_step_se_given_body[TB_EFFECT_MAX_PARAMS];
    /// The step's model confidence set: the step taken and every candidate
    /// at this step that passed the same tests with an AICc within
    /// daicc_indist of the best of them, best AICc first (`confidence_set`
    /// of the step). One member: the data choose; more: the step is the set.
    /// 0: not known (the backward check changed the steps before it).
    tb_conf_member conf[TB_MAX_CONF];
    int n_conf;
} tb_ext_step;

/// A step fitted on the side (tb_discover_opts.probe), alone on the base model.
typedef struct tb_probe {
    char name[64];             ///< the step ("" when none was asked, or when it is the leading step itself)
    bool fitted;               ///< false: see reason
    char reason[160];
    double p_value;            ///< nested F test against the base model
    double reduction_pct;      ///< held-out reduction against the base model (NaN: not scored, its p value
                               ///< being far above the threshold)
    bool passes;               ///< it passes the leading step's tests (significance, held-out gain, determined)
} tb_probe;

/// The leading cause named on one subset of the trials.
typedef struct tb_subset_answer {
    char subset[256];          ///< "all", a declared subset, or a resample ("without pattern p3")
    char effect[64];           ///< the leading step's name ("none" when nothing is supported)
    char skipped[256];         ///< why the subset could not be run ("" when it was)
    double reduction_pct;      ///< a declared subset's leading step: its held-out reduction there (NaN otherwise)
    tb_probe whole;            ///< a declared subset naming another cause: the whole set's leading step fitted
                               ///< on it (whole.name "" otherwise)
} tb_subset_answer;

/// The forecast score (docs/formats.md "Forecast score"): RMS 2-D position
/// error (m) of the held-out trials after from_s seconds, each trial's
/// nuisances and pose fitted on its first from_s seconds only.
typedef struct tb_forecast {
    double from_s;             ///< the first part (s)
    double rms_before, rms_after; ///< base model, the named (extended) model
    double edmd;               ///< the EDMD yardstick, its pose aligned on the same first part
    double kinematic;          ///< a per-trial kinematic curve with the physics' free numbers per trial
    int trials;                ///< held-out trials forecast
    long simulations;          ///< simulations the forecasts ran
    char decides[16];          ///< the score behind the held-out test: "heldout" (every held-out trial from
                               ///< rest), "forecast" (every one in motion) or "mixed" (each trial by its start)
    char metric[320];
} tb_forecast;

/// One pattern's base coefficients (docs/formats.md "Coefficients per pattern").
typedef struct tb_pattern_coefs {
    double bias_deg, amp_deg, freq_hz;
    int trials;                ///< trials of this pattern (training and held-out)
    double value[TB_BASE_NPARAMS], se[TB_BASE_NPARAMS]; ///< C_D, K_D, C_Lbeta, d on its trials alone (SE NaN: held)
    bool held[TB_BASE_NPARAMS];///< not identifiable on these trials (relative SE above 50 %, or confounded): held at
                               ///< the campaign's value, which `value` then is
    double rms_m;              ///< RMS position error per coordinate of the pattern's fit (m)
    bool converged;            ///< its fit ended by its convergence test
    bool failed;               ///< its fit failed (values NaN; tb_per_pattern.note says why)
} tb_pattern_coefs;

/// The base coefficients fitted pattern by pattern (the paper's Table 2 for
/// any campaign): the extended model's effects and terms held, its
/// coefficient laws folded into the coefficients, each pattern's trials
/// fitted alone, with their own nuisances.
typedef struct tb_per_pattern {
    bool done;                 ///< false: see note
    int nb;                    ///< coefficients fitted per pattern, in coef
    int coef[TB_BASE_NPARAMS]; ///< which (0 C_D, 1 K_D, 2 C_Lbeta, 3 d), ascending: the campaign's base fit's, or
                               ///< for an unknown robot whose C_D is undetermined those its identification determines
    double campaign[TB_BASE_NPARAMS]; ///< the campaign's values (the extended model's c0)
    int n;
    tb_pattern_coefs *p;       ///< n rows (owned; freed by tb_discovery_free)
    bool varies[3];            ///< bias, amplitude, frequency: takes two or more values over the patterns
    long simulations;          ///< simulations these fits ran (not in tb_discovery.simulations)
    char note[256];
} tb_per_pattern;


/// Result of tb_discover.
/// Kinds of discovery's fits, for the convergence counts (docs/formats.md
/// "Convergence"): the identification and base model, the listed effects'
/// fits, the extension's steps, the extension's screening fits (the
/// candidate's own parameters, a few iterations), the held-out trials'
/// nuisances, the resamples' warm refits and their held-out nuisances, and
/// the rest (coefficients per pattern, subsets' probes).
typedef enum tb_fit_kind {
    TB_FIT_KIND_BASE, TB_FIT_KIND_CANDIDATE, TB_FIT_KIND_STEP, TB_FIT_KIND_SCREEN, TB_FIT_KIND_HELDOUT,
    TB_FIT_KIND_FOLD, TB_FIT_KIND_OTHER, TB_FIT_KINDS
} tb_fit_kind;

/// Its name in the JSON.
const char *tb_fit_kind_name(tb_fit_kind k);

typedef struct tb_discovery {
    tb_effect_id effect;       ///< the named effect, or TB_EFFECT_NONE
    tb_candidate cand[TB_EFFECT_COUNT]; ///< cand[0] is the base model
    bool indist[TB_EFFECT_COUNT];       ///< candidates the data cannot tell apart from the named one
    /// Library terms the data cannot tell apart from the leading step (they
    /// pass its tests with an AICc within daicc_indist of it), the leading
    /// step itself included when it is a term; listed in `indistinguishable`.
    char indist_terms[4][48];
    int n_indist_terms;
    /// The leading step's model confidence set: the step discovery took and
    /// every candidate that passes the same tests with an AICc within
    /// daicc_indist of the best of them, best AICc first (`confidence_set`).
    /// One member: the data choose; more: the answer is the set, and the
    /// member taken is named by the rule in docs/discovery.md, not by the data.
    tb_conf_member conf[TB_MAX_CONF];
    int n_conf;
    int n_trials, n_train, n_heldout;
    size_t n_obs;              ///< training residuals (2 per sample)
    double noise_m;            ///< measurement noise per coordinate from second differences
    double n_eff_common;
    /// Pooled over every sample: correlation of the base model's along-track
    /// position error with its surge speed, and of the cross-track error with
    /// its yaw rate (residual correlation with the states).
    double corr_along_u, corr_cross_r;
    char holdout_desc[256];
    char metric[256];
    char signature[2048];
    char base_desc[384];
    tb_trial_residual *trials; ///< n_trials rows
    int n_steps;               ///< the extended model: n_steps steps in the order added (0: none supported)
    tb_ext_step steps[TB_MAX_STEPS];
    char extension_note[512];  ///< steps dropped by the backward check, why the extension stopped
    int n_resamples;           ///< resamples the stability was measured on
    char resampling[256];      ///< how they were made
    char resamples_skipped[512]; ///< folds skipped (named, with the reason)
    bool leading_stable;       ///< every entry of leading_by_subset names the same leading cause
    int n_subsets;
    tb_subset_answer leading_by_subset[TB_MAX_SUBSETS + 16];
    tb_probe probe;            ///< tb_discover_opts.probe, fitted (probe.name "" without one)
    char nu_phase[16];         ///< "manifest", "fitted" or "mixed": where the trials' tail-beat phases come from
    char nu_start[32];         ///< "rest", "measured", "estimated" or "mixed": the trials' initial body state
    int n_nuisances;           ///< per-trial nuisance parameters fitted on the training trials (counted in k)
    int n_start_priors;        ///< trials whose fitted u0, v0, r0 have the measured values as priors
    double prior_sigma_uvr[3]; ///< median over those trials of the priors' sigmas (m/s, m/s, rad/s)
    double meas_sd_uvr[3];     ///< median per-sample scatter of their measured u, v, r columns
    double prior_widening;     ///< factor on every prior's sigma (1: at their SEs; above 1 when the model missed
                               ///< the measured starts by more than 6 SEs on average: the Birge ratio)
    long robust_discounted, robust_samples; ///< samples rejected as tracking glitches, of all samples read
    double elapsed_s;
    long simulations;
    /// A stage after the extension that failed (its name, e.g. "residual analysis"; "" when every stage
    /// ran), with its status and message. The answer and the other stages stand: tb_discover still
    /// returns TB_OK, the outputs say which part is missing, and the command exits non-zero.
    char failed_stage[48];
    tb_status failed_status;
    char failed_error[512];
    /// The nonlinear fits the answer rests on (base model, candidates, steps, held-out nuisances, folds):
    /// how many ended by their convergence test, how many at an iteration cap (docs/formats.md "Convergence").
    int fits, fits_converged, fits_at_cap;
    /// Of the converged: those with a global parameter on one of its bounds (held there by the test).
    int fits_on_bound;
    /// The same by kind of fit (TB_FIT_KIND_*): fits, converged, at_cap.
    int fits_by_kind[TB_FIT_KINDS][3];
    tb_yardstick yardstick;    ///< EDMD yardstick (fitted false when it could not be fitted)
    tb_forecast forecast;      ///< the forecast score beside the held-out one
    tb_identifiability ident;  ///< unknown-robot identification (done false otherwise)
    tb_per_pattern per_pattern; ///< the base coefficients pattern by pattern (tb_discover_opts.per_pattern)
    /// The extended model as a model (tb_model_file_write): the robot with the fitted base coefficients
    /// (and an unknown robot's identified body), the variant, and in model.fx the extension's effects and
    /// terms at their fitted values.
    tb_robot model_robot;
    tb_model_opts model;
    /// The trials to run next (design.h), when the caller planned them (discover --design N; NULL: not
    /// planned); written as the JSON's `design` section, freed by tb_discovery_free().
    struct tb_plan *design;
} tb_discovery;

/// Runs discovery on the manifest's trajectory trials (video sources are an
/// error: track them first). `out` is freed with tb_discovery_free(). A
/// failure before the answer is complete returns its status (out then holds
/// nothing); one in a later stage returns TB_OK with out->failed_stage set. Turns
/// GSL's abort-on-error handler off for its duration (restored on return), so
/// do not run it concurrently with other code that sets GSL's handler.
tb_status tb_discover(const tb_manifest *man, const tb_discover_opts *o, tb_discovery *out);
void tb_discovery_free(tb_discovery *d);
/// Records that `stage`, after the answer, failed with st (its message from
/// tb_last_error()): the first such stage only, none when st is TB_OK
/// (tb_discovery.failed_stage).
void tb_discovery_stage_failed(tb_discovery *d, const char *stage, tb_status st);

/// Writes the Discovery result JSON of docs/formats.md (and more fields).
void tb_discovery_write_json(FILE *f, const tb_manifest *man, const tb_discovery *d);
/// Writes the extended model (model_robot, model) as a model file
/// (docs/formats.md, "Model file") to `path` (atomically).
tb_status tb_discovery_write_model(const char *path, const tb_discovery *d);
/// Writes the per-trial residual table (CSV) to `path` (atomically).
tb_status tb_discovery_write_table(const char *path, const tb_manifest *man, const tb_discovery *d);

#ifdef __cplusplus
}
#endif
#endif
