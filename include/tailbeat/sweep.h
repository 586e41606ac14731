/// \file sweep.h
/// The paper's parameter sweeps (Figs 4-9) by steady-state shooting with
/// continuation along each sweep, two series at a time on two threads.
#ifndef TAILBEAT_SWEEP_H
#define TAILBEAT_SWEEP_H

#include "tailbeat/steady.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef enum tb_sweep_series {
    TB_SWEEP_BIAS,       ///< Figs 4, 9a: bias 10-40 deg at 15 deg, 0.9 Hz
    TB_SWEEP_AMPLITUDE,  ///< Figs 5, 9b: amplitude 5-25 deg at bias 20 deg, 0.9 Hz
    TB_SWEEP_FREQUENCY,  ///< Figs 6, 9c: frequency 0.5-1.3 Hz at bias 20 deg, 15 deg
    TB_SWEEP_FWD_AMPLITUDE, ///< Figs 7a, 8a: bias 0, amplitude 5-25 deg, 0.9 Hz, with/without body motion
    TB_SWEEP_FWD_FREQUENCY, ///< Figs 7b, 8b: bias 0, 15 deg, frequency 0.5-1.3 Hz, with/without body motion
    TB_SWEEP_NSERIES
} tb_sweep_series;

#define TB_SWEEP_MAX_POINTS 64

typedef struct tb_sweep_point {
    double bias_deg, amp_deg, freq_hz;
    tb_steady s;          ///< the model as given (body motion per the options)
    tb_steady s_nobody;   ///< forward series only: without body motion (27)
    tb_status status;     ///< TB_OK, or why `s` has no solution (its figures are then NaN)
    tb_status status_nobody; ///< the same for `s_nobody` (forward series)
    char error[256];      ///< message of the failure of `s` ("" when none)
    char error_nobody[256]; ///< message of the failure of `s_nobody`
} tb_sweep_point;

typedef struct tb_sweep {
    int n[TB_SWEEP_NSERIES]; ///< points per series (every point tried, failed ones included)
    int nfailed;             ///< steady-state solves that failed, over all series
    tb_sweep_point p[TB_SWEEP_NSERIES][TB_SWEEP_MAX_POINTS];
} tb_sweep;

/// Sweep resolution: points per series (default 13, at most TB_SWEEP_MAX_POINTS).
typedef struct tb_sweep_opts {
    int points;
    int threads;          ///< 1 or 2 (default 2)
    tb_steady_opts steady;
} tb_sweep_opts;

tb_sweep_opts tb_sweep_opts_default(void);

/// Runs all five series. `opts` may be NULL. A point that fails does not stop
/// its series (the next one continues from the last solved point): every
/// point is kept in `out` with its status, and the call then returns the first
/// failure's status with a message counting the failed points. Any other error
/// (bad options) leaves `out` empty.
tb_status tb_sweep_run(const tb_robot *robot, const tb_model_opts *mo, const tb_sweep_opts *opts, tb_sweep *out);

/// Name of a series ("bias", "amplitude", ...).
const char *tb_sweep_series_name(tb_sweep_series s);

#ifdef __cplusplus
}
#endif
#endif
