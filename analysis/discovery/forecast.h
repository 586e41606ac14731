// The forecast score (private to analysis/; docs/formats.md "Forecast
// score"): each held-out trial's nuisances and pose fitted on its first
// from_s seconds only, the rest predicted open-loop and scored without any
// refit. Beside it, a per-trial kinematic curve with as many free numbers
// as the physics has per trial, fitted on the same first part and
// extrapolated.
#ifndef TB_FORECAST_H
#define TB_FORECAST_H

#include <stdbool.h>
#include <stddef.h>

#include "tailbeat/discover.h"
#include "trajfit.h"

// Samples of trial t in its first from_s seconds (t[k] - t[0] < from_s), or
// 0 when the trial cannot be forecast: fewer than DZ_FC_MIN_FIRST samples
// there, or none after.
#define DZ_FC_MIN_FIRST 8
size_t dz_fc_first(const dz_trial *t, double from_s);

// Forecast sum of squared 2-D errors of p on the trials idx, over their
// samples after c->forecast_from_s: each trial's nuisances fitted (phase
// multi-start, then at most max_iter iterations with the model fixed) and
// its rigid pose aligned on its first part alone, the whole trial simulated
// with them. p is not changed (the nuisances are fitted on a scratch copy).
// Trials that cannot be forecast are left out; ss_trial (may be NULL, nidx
// entries) receives each trial's sum and n_trial its samples (0: left out).
// A simulation that fails scores the evaluator's penalty.
int dz_forecast_ss(dz_campaign *c, const int *idx, int nidx, const dz_params *p, int max_iter, double *ss, size_t *n,
                   double *ss_trial, size_t *n_trial);

// The kinematic curve of `nfree` free numbers (3..7): position (x0, y0),
// heading h0, then speed s0, turn rate r0, speed slope s1 and heading
// curvature a, in that order, the rest 0: heading h0 + r0 tau + a tau^2,
// speed s0 + s1 tau, tau = t - t[0], position its integral from (x0, y0).
#define DZ_KIN_MAXP 7
void dz_kin_curve(const double *q, int nfree, const double *t, size_t n, double *x, double *y);

// Fits the curve (nfree numbers) on trial t's first k samples and scores
// its extrapolation: squared 2-D error over samples k..n-1 into *ss; q
// (may be NULL, DZ_KIN_MAXP) receives the fitted numbers.
int dz_kin_forecast_ss(const dz_trial *t, size_t k, int nfree, double *ss, double *q);

// Free numbers per trial of the physics on trial t: its pose (3) and the
// nuisances fitted for it.
int dz_fc_trial_free(const dz_trial *t, const dz_params *p);

// Sets c->forecast_from_s: from_s, or, when it is 0, one tail beat (the
// period of the campaign's median tail-beat frequency).
void dz_fc_setup(dz_campaign *c, double from_s);

// out->forecast from the scores already made (the base model's and the
// extended model's forecast_rms_m, the EDMD yardstick's) and the kinematic
// yardstick on the held-out trials test (ntest; with `all`, every trial, as
// with leave-one-pattern-out, where each was held out once), each with as
// many free numbers as the physics `p` has on it.
void dz_fc_summary(dz_campaign *c, const int *test, int ntest, bool all, const dz_params *p, tb_discovery *out);

#endif
