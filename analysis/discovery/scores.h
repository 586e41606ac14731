// Scores shared by the leading step (candidates.c) and the extension
// (extend.c, resample.c), below both (private to analysis/).
#ifndef TB_SCORES_H
#define TB_SCORES_H

#include <stddef.h>

#include "tailbeat/discover.h"
#include "trajfit.h"

// Sum of squared 2-D errors of p on the held-out trials idx, their nuisances
// (phase, initial velocities) fitted first with the model held fixed and
// kept in p->nu when they fit better, in at most max_iter iterations
// (DZ_HELDOUT_ITER: discovery's own scores).
#define DZ_HELDOUT_ITER 15
// Where trials start in motion (start 'm' or 'e') and c->forecast_from_s is
// set, the sum is the one that decides: on those trials the forecast score
// (forecast.h) over their samples after the first part, on trials from rest
// and trials too short to forecast the whole-trial score above; n counts
// the samples scored. From rest alone it is the whole-trial score.
int dz_heldout_ss(dz_campaign *c, const int *idx, int nidx, dz_params *p, int max_iter, double *ss, size_t *n);

// The parts of held-out scores, summed over calls: the whole-trial score
// (nuisances refitted on the whole trial) and the forecast score, each on
// every trial it could score.
typedef struct dz_fc_acc {
    double ss_refit, ss_fc;
    size_t n_refit, n_fc;
} dz_fc_acc;
// dz_heldout_ss adding its parts to *acc (NULL: dz_heldout_ss itself, which
// runs the forecast only where it decides).
int dz_heldout_score(dz_campaign *c, const int *idx, int nidx, dz_params *p, int max_iter, double *ss, size_t *n,
                     dz_fc_acc *acc);
// RMS (m) of a part (NaN without samples).
double dz_fc_rms(double ss, size_t n);

// p-value of the nested F test of a model with rss1 (np1 free model
// parameters, effective sample size n_eff1) against the model it extends by
// q parameters (rss0), on nobs residuals of ntrain trials (3 pose parameters
// each). Correlated residuals inflate the numerator by about nobs/n_eff, so
// the statistic and its denominator degrees of freedom are scaled by n_eff/nobs.
double dz_nested_p(double rss0, double rss1, double nobs, double n_eff1, int q, int np1, int ntrain, double *f_stat);

// AICc of a fit with residual sum of squares rss over nobs residuals, k
// counted parameters and the effective sample size n_eff (inf when n_eff
// leaves no degrees of freedom).
double dz_aicc(double rss, double nobs, double n_eff, double k);

// Whether a fit with AICc a could, fitted on to convergence, come within
// `margin` of the best fit's a_best: a fit that stopped short can still
// lose about its Gauss-Newton decrement in AICc, and so can the best one
// (dec, dec_best; a converged fit's counts as 0). What the fits a step's
// choice rests on must settle (extend.c, candidates.c).
bool dz_within_reach(double a, bool converged, double dec, double a_best, bool converged_best, double dec_best,
                     double margin);

// A new entry of out->leading_by_subset for `subset` (no cause named yet,
// no reduction, no probe of the whole set's step), or NULL when it is full.
tb_subset_answer *dz_subset_answer_add(tb_discovery *out, const char *subset);

// Name of step k of out's extension ("current", "sway:v*abs(v)"; "none"
// when there is no such step).
const char *dz_step_name(const tb_discovery *out, int k);

#endif
