/// \file model.h
/// The dynamic model of the paper: planar rigid-body dynamics with added mass
/// (5)-(7), Lighthill's large-amplitude elongated-body theory for a rigid tail
/// (8)-(18), body drag, lift and drag moment (19)-(24), tail beat (25), with the
/// variants of Secs 3.4 and 4 and the physical effects that discovery tests.
///
/// State y = [X, Y, psi, u, v, r] (pool position m, heading rad, body-frame
/// surge and sway velocity m/s, yaw rate rad/s), plus the tail angle alpha
/// (rad) as y[6] when the servo lag is on. With a water current the body-frame
/// velocities in the state are those relative to the water.
#ifndef TAILBEAT_MODEL_H
#define TAILBEAT_MODEL_H

#include <stdbool.h>

#include "tailbeat/robot.h"
#include "tailbeat/status.h"

#ifdef __cplusplus
extern "C" {
#endif

#define TB_NSTATE_MAX 7

/// An open-loop tail-beat pattern (25): alpha(t) = bias + amp sin(2 pi f t + phase).
typedef struct tb_pattern {
    double bias_rad;
    double amp_rad;
    double freq_hz;
    double phase_rad;
} tb_pattern;

/// Builds a pattern from degrees and hertz.
tb_pattern tb_pattern_deg(double bias_deg, double amp_deg, double freq_hz);

/// Checks a pattern (finite, 0 < freq <= 20 Hz, |bias| + amp < 90 deg, amp >= 0).
tb_status tb_pattern_validate(const tb_pattern *p);

typedef enum tb_drag_law {
    TB_DRAG_FIXED,   ///< constant C_D, K_D
    TB_DRAG_ADAPTED  ///< (29)-(30): C_D = C'_D0 + C'_D1 a0^2, K_D = K'_D0 + K'_D1 |a0|
} tb_drag_law;

typedef enum tb_lift_law {
    TB_LIFT_BETA,    ///< (20): F_L = 1/2 rho |V|^2 S C_Lb beta
    TB_LIFT_BIAS     ///< (31): F_L = 1/2 rho |V|^2 S C'_Lb alpha0
} tb_lift_law;

#define TB_MAX_TERMS 8
#define TB_TERM_NVAR 6  ///< u, v, r, alpha, alphadot, amp
#define TB_TERM_NSTATEVAR 5 ///< the first five: the body's and the tail's state (the default library's factors)

/// The body equation a library term is added to: (5) surge, (6) sway, (7) yaw.
typedef enum tb_equation { TB_EQ_SURGE, TB_EQ_SWAY, TB_EQ_YAW } tb_equation;

/// A term of the open library (docs/formats.md "Extension of the model"):
/// coef * prod_i x_i^(pow_i - abs_i) |x_i|^abs_i over x = (u, v, r, alpha,
/// alphadot, amp), added to the right-hand side of its body equation before the
/// added-mass solve. u, v are water-relative body velocities (m/s), r the yaw
/// rate (rad/s), alpha and alphadot the realised tail angle (rad) and rate
/// (rad/s), amp the trial's commanded tail-beat amplitude (rad, a constant of
/// the trial: a term in it is a coefficient that depends on the amplitude). Parse and format with tb_term_parse()/tb_term_format() (terms.h).
typedef struct tb_term {
    tb_equation eq;
    unsigned char pow[TB_TERM_NVAR]; ///< exponent of each variable, abs() factors included (u*abs(u): pow[0] = 2)
    unsigned char absmask;  ///< bit i: one of variable i's factors is abs() (only u, v, r: bits 0-2)
    double coef;            ///< N (surge, sway) or N m (yaw) per unit of the term
} tb_term;

/// Value of the term's product (without coef) at x = (u, v, r, alpha, alphadot, amp).
double tb_term_eval(const tb_term *t, const double x[TB_TERM_NVAR]);

/// Physical effects beyond the paper's model (docs/formats.md, discovery).
/// The defaults (tb_effects_none()) switch every one off.
/// A coefficient law (discover's steps of kind `law`): the coefficient in
/// use becomes c0 + c1 g for each pattern, g a factor of the commanded
/// pattern (tb_law_g).
typedef enum { TB_LAW_CD, TB_LAW_KD, TB_LAW_CL, TB_LAW_TAIL_DEPTH, TB_LAW_NCOEF } tb_law_coef;
typedef enum { TB_LAW_ABS_BIAS, TB_LAW_BIAS2, TB_LAW_AMP, TB_LAW_AMP2, TB_LAW_FREQ, TB_LAW_NFACTOR } tb_law_factor;
#define TB_MAX_LAWS 4
typedef struct tb_law {
    tb_law_coef coef;        ///< C_D, K_D (kg m^2), C_Lbeta (or the lift (31)'s coefficient) or the tail depth (m)
    tb_law_factor factor;    ///< |bias|, bias^2, amp, amp^2 (rad, rad^2) or freq (Hz)
    double c1;               ///< the coefficient's change per unit of the factor
} tb_law;

/// The factor's value for a commanded pattern: |bias|, bias^2, amp, amp^2 (rad) or freq (Hz).
double tb_law_g(tb_law_factor factor, const tb_pattern *pat);
/// "cd", "kd", "cl_beta", "tail_depth"; "abs(bias)", "bias^2", "amp", "amp^2", "freq" ("?" out of range).
const char *tb_law_coef_name(int coef);
const char *tb_law_factor_name(int factor);
/// The law named by the ncoef characters at coef and the nfactor at factor
/// ("cd", "amp"); false when either is not a name above.
bool tb_law_lookup(const char *coef, size_t ncoef, const char *factor, size_t nfactor, int *c, int *f);

typedef struct tb_effects {
    double current_vx_mps, current_vy_mps; ///< uniform water current, pool frame
    double servo_tau_s;      ///< first-order servo lag; 0: the tail follows exactly
    double bias_offset_rad;  ///< servo zero offset added to the bias
    double aoa_cd1;          ///< extra C_D per bias^2 (1/rad^2), using |alpha0|
    double aoa_kd1_kgm2;     ///< extra K_D per |bias| (kg m^2/rad)
    double linear_drag_nspm; ///< added linear surge damping b (N s/m)
    double flex_gain;        ///< tail amplitude gain (1: rigid)
    double flex_lag_rad;     ///< tail phase lag (0: rigid)
    double timebase_scale;   ///< true time / recorded time (1: exact clock)
    int nterms;              ///< library terms in use (0..TB_MAX_TERMS)
    tb_term term[TB_MAX_TERMS]; ///< open-library terms added to (5)-(7)
    int nlaws;               ///< coefficient laws in use (0..TB_MAX_LAWS)
    tb_law law[TB_MAX_LAWS]; ///< applied by tb_model_init to the coefficients in use
} tb_effects;

tb_effects tb_effects_none(void);

/// Model variant options.
typedef struct tb_model_opts {
    tb_drag_law drag;        ///< default TB_DRAG_FIXED
    tb_lift_law lift;        ///< default TB_LIFT_BETA
    bool body_motion;        ///< tail force with body motion (13) or without (27); default true
    tb_effects fx;           ///< default none
    bool servo_periodic;     ///< with a servo lag: the tail in closed form (6 states, no lag state): on its
                             ///< periodic response from t = 0, or with servo_from_rest its exact response from
                             ///< rest (default false: the lag state y[6])
    bool servo_from_rest;    ///< with servo_periodic: the servo stands at the command's start angle at t = 0
                             ///< and its transient decays as exp(-t/tau) (exact for a first-order lag)
    bool drag_floor;         ///< an effect or law that takes C_D or K_D below 0 at a pattern leaves it at 0
                             ///< there (default false: an error). A fit's objective is then continuous where
                             ///< its search crosses that edge, instead of a failed simulation's penalty.
} tb_model_opts;

tb_model_opts tb_model_opts_default(void);

/// The resolved model: coefficients fixed for one pattern and variant.
typedef struct tb_model {
    tb_pattern pat;          ///< commanded pattern
    tb_model_opts opts;
    int nstate;              ///< 6, or 7 with the servo lag (6 when it is periodic in closed form)
    // resolved constants
    double m1, m2, J3;       ///< m_b - X_dVx, m_b - Y_dVy, J_bz - N_dw
    double mt;               ///< tail virtual mass per length, pi/4 rho d^2
    double L, c;             ///< tail length, joint distance
    double qS;               ///< 1/2 rho S
    double tail_d;           ///< tail depth d (m): mt = pi/4 rho d^2
    double rho;              ///< water density (kg/m^3)
    double cd, kd, cl;       ///< drag, moment and lift coefficients in use
    double alpha0_eff;       ///< effective bias (bias + offset)
} tb_model;

/// Forces and kinematics at one instant (for output and averages).
typedef struct tb_forces {
    double alpha, alpha_dot;  ///< tail angle and rate actually realised
    double beta;              ///< angle of attack, atan2(v, u) (0 at rest)
    double fhx, fhy, mhz;     ///< tail force (16)-(17) and moment (18), body frame
    double fx, fy, mz;        ///< totals (22)-(24)
    double vdot[3];           ///< du/dt, dv/dt, dr/dt
} tb_forces;

/// Resolves the model; validates robot and pattern.
tb_status tb_model_init(tb_model *m, const tb_robot *robot, const tb_pattern *pat,
                        const tb_model_opts *opts);

/// Commanded tail angle and its first two derivatives at time t (25), with
/// the tail-flex gain and lag applied.
void tb_model_tail_cmd(const tb_model *m, double t, double a[3]);

/// Tail angle (rad) at time t on the servo's periodic response to the
/// command: alpha0 + A g sin(w t + phase - lag - atan(w tau)), g = 1/sqrt(1 +
/// (w tau)^2). The initial y[6] for a tail that is already beating, as the
/// model without servo lag assumes; with it the servo-lag model tends to the
/// rigid-servo model as tau -> 0. Without servo lag: the commanded angle.
double tb_model_tail_periodic(const tb_model *m, double t);

/// Right-hand side dy/dt = f(t, y). `out` (may be NULL) receives the forces.
/// Returns 0, or >0 when the state is not finite (recoverable for CVODE).
int tb_model_rhs(const tb_model *m, double t, const double *y, double *ydot, tb_forces *out);

/// Extra forces and moment (N, N, N m) added to the right-hand sides of
/// (5)-(7) before the added-mass solve, on top of the model's own terms: the
/// sensitivity solver perturbs the model with them.
typedef struct tb_model_extra {
    double force[3];  ///< added to the right-hand sides of (5), (6) (N) and (7) (N m)
} tb_model_extra;

/// tb_model_rhs with `extra` (may be NULL) added to (5)-(7).
int tb_model_rhs_extra(const tb_model *m, double t, const double *y, const tb_model_extra *extra, double *ydot,
                       tb_forces *out);

/// The state variables a term is made of at (t, y): x = (u, v, r, alpha,
/// alphadot) with the realised tail angle and rate.
void tb_model_term_vars(const tb_model *m, double t, const double *y, double x[TB_TERM_NVAR]);

/// Kinetic energy 1/2 (m1 u^2 + m2 v^2 + J3 r^2) of the body with added mass.
double tb_model_energy(const tb_model *m, const double *y);

#ifdef __cplusplus
}
#endif
#endif
