// Shared by the files of the trajectory fit (trajfit.c the evaluator,
// trajfit_lsq.c the least-squares problem, trajfit_nuis.c the nuisances'
// fits and the phase scan); private to them.
#ifndef TB_TRAJFIT_INT_H
#define TB_TRAJFIT_INT_H

#include <stdbool.h>
#include <stddef.h>

#include "trajfit.h"

// A job's length, for running the longest first.
typedef struct job_len {
    size_t n;
    int job;
} job_len;
// Longest first, then in job order (qsort).
int dz_cmp_longest(const void *a, const void *b);

// Accumulates the lag-0 and lag-1 sums of the interleaved residuals res (2 n).
void dz_acf_accumulate(const double *res, size_t n, double *s0, double *s1);
// The model's initial body velocities (water-relative, per true second) into y0[3..6).
void dz_initial_state(const dz_trial *t, const double *uvr, double scale, double cx, double cy, double *y0);

// One least-squares fit (dz_fit without the separable case or the priors' widening).
int dz_fit_once(dz_campaign *c, const int *idx, int nidx, dz_params *p, int np, const dz_pdesc *d, int max_iter,
                dz_fit_result *r);
// Widens every prior of the campaign once, when the fit r misses them grossly.
bool dz_widen_priors(dz_campaign *c, const dz_fit_result *r);
// The factor on every prior's sigma (1: none).
double dz_prior_scale(const dz_campaign *c);

#endif
