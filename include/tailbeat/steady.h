/// \file steady.h
/// Periodic steady state of a tail-beat pattern by Newton shooting over one
/// tail-beat period, and the turning radius and period computed exactly from
/// the rigid motion the body makes in one cycle.
#ifndef TAILBEAT_STEADY_H
#define TAILBEAT_STEADY_H

#include <stdbool.h>

#include "tailbeat/model.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef struct tb_steady_opts {
    double rtol, atol;       ///< integrator tolerances (default 1e-8, 1e-10)
    double newton_tol;       ///< on the scaled periodicity residual (default 1e-9)
    int max_iter;            ///< quasi-Newton iterations (default 40)
    int warmup_cycles;       ///< plain cycles from rest before Newton when the averaged-model start is not used (default 1)
    int samples;             ///< samples of the final cycle for averages (default 128)
    bool has_guess;          ///< start the shooting from `guess` instead of warming up from rest
    double guess[4];         ///< body state (u, v, r[, alpha]) at t = 0, e.g. a neighbouring pattern's (alpha unused: the servo's periodic response gives it)
} tb_steady_opts;

tb_steady_opts tb_steady_opts_default(void);

typedef struct tb_steady {
    bool straight;           ///< the orbit does not turn (|dpsi per cycle| < 1e-9 rad)
    double radius_m;         ///< mean distance of C from the orbit centre over a cycle (NaN if straight)
    double radius_strobe_m;  ///< radius of the once-per-cycle (stroboscopic) circle
    double period_s;         ///< turning period, 2 pi / |mean yaw rate| (NaN if straight)
    double speed_mps;        ///< mean speed along the orbit (radius x orbit rate; or distance/time)
    double speed_abs_mps;    ///< cycle mean of |V_C| (relative to the water)
    double beta0_rad;        ///< (28): cycle mean of |beta|
    double beta_mean_rad;    ///< cycle mean of beta (signed)
    double thrust_n;         ///< (26): cycle mean thrust along the mean heading
    double yaw_rate_radps;   ///< mean yaw rate, dpsi / T (negative: clockwise)
    double dpsi_rad;         ///< heading change per tail-beat cycle
    double dx_m, dy_m;       ///< displacement per cycle in the body frame at phase 0
    double state[TB_NSTATE_MAX]; ///< periodic body state (u, v, r[, alpha]) at t = 0 in state[3..]
    double center_x_m, center_y_m; ///< orbit centre (water frame) when the cycle starts at the origin, heading 0
    double drift_vx_mps, drift_vy_mps; ///< drift of the orbit centre in the pool (the water current)
    int iterations;          ///< quasi-Newton iterations used
    long cycles;             ///< tail-beat cycles integrated in all
    double residual;         ///< final scaled periodicity residual
} tb_steady;

/// Solves for the periodic orbit of `m`. Radius and centre are those of the
/// orbit in the water's frame (with a current the pool-frame orbit drifts at
/// drift_vx/vy); times, rates and speeds are in recorded time (true time /
/// timebase scale), as tb_simulate() writes them. Fails with TB_ERR_SOLVER (message
/// naming the pattern) when Newton does not converge.
tb_status tb_steady_solve(const tb_model *m, const tb_steady_opts *o, tb_steady *out);

#ifdef __cplusplus
}
#endif
#endif
