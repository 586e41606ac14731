/// \file orbit.h
/// Turning radius, period and orbit drift from a trajectory, with honest
/// uncertainties (issue: orbit analysis). Interface of `tailbeat orbit`.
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
    double t_from_s, t_to_s;  ///< analysis window; NaN: automatic steady-turning detection
    bool fit_drift;           ///< fit a centre moving at constant velocity (default true)
    bool cycle_average;       ///< fit the cycle-averaged path instead of through the weave
    double freq_hz;           ///< tail-beat frequency for averaging; NaN: from metadata
    int bootstrap;            ///< block-bootstrap replicates (default 200)
    unsigned long seed;       ///< bootstrap seed
    tb_orbit_protocol protocol;
    size_t min_points;        ///< fewer valid points is an error (default 20)
} tb_orbit_opts;

tb_orbit_opts tb_orbit_opts_default(void);

/// Result. Fields are NaN where they do not apply.
typedef struct tb_orbit {
    bool straight;            ///< straight swimming: no meaningful circle
    bool drift_significant;   ///< drift differs from zero at the 5 % level
    char warning[256];        ///< e.g. "less than one revolution"; "" when none
    char method[64];          ///< "geometric fit through the weave", ...
    double radius_m, radius_se_m;
    double period_s, period_se_s;
    double center_x_m, center_y_m, center_se_m;
    double drift_vx_mps, drift_vy_mps, drift_se_vx_mps, drift_se_vy_mps, drift_p_value;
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
} tb_orbit;

/// Analyses one trajectory. Too few valid points is TB_ERR_INPUT with a
/// message giving how many were found and needed.
tb_status tb_orbit_fit(const tb_traj *tr, const tb_orbit_opts *o, tb_orbit *out);

/// Geometric circle fit (orthogonal distances, GSL nonlinear least squares),
/// seeded by an algebraic (Hyper/Taubin) fit. c = {cx, cy, r}; se may be NULL.
tb_status tb_circle_fit(const double *x, const double *y, size_t n, double c[3], double se[3]);

#ifdef __cplusplus
}
#endif
#endif
