/// \file orbit.h
/// Turning radius, period and orbit drift from a trajectory, with honest
/// uncertainties. Interface of `tailbeat orbit`.
#ifndef TAILBEAT_ORBIT_H
#define TAILBEAT_ORBIT_H

#include <stdbool.h>
#include <stddef.h>

#include "tailbeat/traj.h"

#ifdef __cplusplus
extern "C" {
#endif

#define TB_ORBIT_MAX_REV 256

typedef enum tb_orbit_protocol {
    TB_ORBIT_FIT,        ///< circle / trochoid fits (default)
    TB_ORBIT_YARDSTICK   ///< the paper's hand protocol (Sec 3.1)
} tb_orbit_protocol;

/// Options; start from tb_orbit_opts_default().
typedef struct tb_orbit_opts {
    double t_from_s, t_to_s;  ///< analysis window, s; NaN t_from_s: start after the start-up transient
                              ///< (never before `# t_start:`), NaN t_to_s: to the end
    bool fit_drift;           ///< fit a centre moving at constant velocity (default true; needs >= 1 revolution)
    bool cycle_average;       ///< fit the path averaged over each tail-beat cycle instead of through the weave
    double freq_hz;           ///< tail-beat frequency, Hz (averaging, window blocks); NaN: `# freq_hz:` metadata
    int bootstrap;            ///< block-bootstrap replicates (default 200; 0: naive errors for independent noise)
    unsigned long seed;       ///< bootstrap seed (default 1)
    tb_orbit_protocol protocol; ///< TB_ORBIT_FIT (default) or TB_ORBIT_YARDSTICK
    size_t min_points;        ///< fewer valid points is an error (default 20, at least 6)
    double straight_turn_rad; ///< a window turning less than this is straight swimming (default 30 deg)
} tb_orbit_opts;

tb_orbit_opts tb_orbit_opts_default(void);

/// Result. Fields are NaN where they do not apply. Standard errors come from
/// a circular block bootstrap of the fit's estimating equations, so they hold
/// for autocorrelated tracking errors.
typedef struct tb_orbit {
    bool straight;            ///< straight swimming: no meaningful circle (radius, period NaN)
    bool drift_significant;   ///< drift differs from zero at the 5 % level
    char warning[256];        ///< e.g. "less than one revolution"; "" when none
    char method[64];          ///< "geometric fit through the weave, drifting centre", ...
    double radius_m, radius_se_m; ///< geometric fit with its sigma^2/(2R) bias removed (or yardstick)
    double period_s, period_se_s; ///< 2 pi / |rate| of the angle about the moving centre (or yardstick)
    double center_x_m, center_y_m, center_se_m; ///< centre at t_center_s; center_se_m: RMS of the two SEs
    double drift_vx_mps, drift_vy_mps, drift_se_vx_mps, drift_se_vy_mps; ///< centre velocity (NaN: not fitted); SEs include drift_floor_mps
    double drift_p_value;     ///< Wald/Hotelling test of zero drift (with drift_floor_mps in the SEs)
    double drift_floor_mps;   ///< noise floor in each drift SE: the coordinates' resolution and the smooth
                              ///< residual (weave) over the window, m/s (NaN: drift not fitted)
    double revolutions;       ///< turns covered by the window
    double t_from_s, t_to_s;  ///< window used
    size_t n_used;            ///< valid samples used
    double rms_residual_m;    ///< RMS orthogonal residual of the fit
    double speed_mps;         ///< mean speed over the window
    double radius_lower_bound_m; ///< straight swimming: 95 % lower bound on the radius
    double heading_drift_radps;  ///< straight swimming: mean turn rate
    double yaw_sign;          ///< +1 counter-clockwise, -1 clockwise
    int nrev;                 ///< complete revolutions with per-revolution figures
    double rev_radius_m[TB_ORBIT_MAX_REV], rev_period_s[TB_ORBIT_MAX_REV];
    double radius_rev_sd_m, period_rev_sd_s;
    // The fit behind the figures above: centre, raw estimates, noise.
    double t_center_s;        ///< time at which center_x/y_m hold: centre(t) = centre + drift (t - t_center)
    double center_se_x_m, center_se_y_m; ///< standard errors of the centre components
    double radius_fit_m, radius_fit_se_m; ///< circle/trochoid fit radius (= radius_m unless yardstick)
    double period_fit_s, period_fit_se_s; ///< angle-regression period (= period_s unless yardstick)
    double radius_raw_m;      ///< geometric fit radius before the sigma^2/(2R) bias correction
    double noise_m;           ///< white tracking-noise SD from second differences of the residuals
    double beat_hz;           ///< tail-beat frequency used (NaN when unknown)
    double heading_drift_se_radps; ///< standard error of heading_drift_radps
    int block_len;            ///< bootstrap block length, samples (0: naive iid errors)
    int bootstrap;            ///< bootstrap replicates used (0: naive iid errors)
    double rev_t_s[TB_ORBIT_MAX_REV + 1]; ///< revolution boundary times (nrev + 1 of them)
    /// Yardstick protocol (Sec 3.1): the line through the leftmost and
    /// rightmost points, and each entry/exit pair (A, B) of one half-plane.
    double yard_line_m[4];    ///< x0, y0, x1, y1 of the yardstick
    int nchord;               ///< chords measured (one per half-revolution)
    double chord_ax_m[TB_ORBIT_MAX_REV], chord_ay_m[TB_ORBIT_MAX_REV], chord_ta_s[TB_ORBIT_MAX_REV];
    double chord_bx_m[TB_ORBIT_MAX_REV], chord_by_m[TB_ORBIT_MAX_REV], chord_tb_s[TB_ORBIT_MAX_REV];
} tb_orbit;

/// Analyses one trajectory. Too few valid points is TB_ERR_INPUT with a
/// message giving how many were found and needed.
tb_status tb_orbit_fit(const tb_traj *tr, const tb_orbit_opts *o, tb_orbit *out);

/// Geometric circle fit (orthogonal distances, GSL nonlinear least squares),
/// seeded by an algebraic (Hyper/Taubin) fit. c = {cx, cy, r}; se may be NULL.
tb_status tb_circle_fit(const double *x, const double *y, size_t n, double c[3], double se[3]);

/// Position of the (drifting) orbit centre at time t_s (m); NaN when straight.
void tb_orbit_center_at(const tb_orbit *o, double t_s, double *cx_m, double *cy_m);

/// Algebraic "Hyper" circle fit (Al-Sharadqah & Chernov 2009, free of the
/// essential bias) on centred and scaled data; c = {cx, cy, r} (m). Fewer than
/// 3 points, identical points and collinear points are TB_ERR_INPUT.
tb_status tb_circle_hyper(const double *x, const double *y, size_t n, double c[3]);

/// Everything tb_circle_fit knows about one fit.
typedef struct tb_circle {
    double cx_m, cy_m, r_m;   ///< geometric (orthogonal distance) fit
    double se[3];             ///< SE of cx, cy, r for independent noise: sigma^2 (J'J)^-1; NaN if n <= 3
    double sigma_m;           ///< residual SD, sqrt(RSS / (n - 3))
    double r_unbiased_m;      ///< r - sigma^2 / (2 r): the fit's essential bias removed
    double seed[3];           ///< the algebraic (Hyper) seed: cx, cy, r
    int iterations;           ///< Levenberg-Marquardt iterations
} tb_circle;

/// tb_circle_fit with its full result.
tb_status tb_circle_fit_ex(const double *x, const double *y, size_t n, tb_circle *out);

#ifdef __cplusplus
}
#endif
#endif
