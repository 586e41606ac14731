// Per-trial nuisances of discovery (private to analysis/): the tail-beat
// phase and the initial body velocities of every trial, which each candidate
// fits for itself (the values that fit best depend on the model).
#ifndef TB_NUISANCE_H
#define TB_NUISANCE_H

#include <stdbool.h>

#include "tailbeat/discover.h"
#include "trajfit.h"

// One block of c->n nuisances (values and SEs) per candidate.
typedef struct dz_nuis_store {
    int n;                  // trials
    dz_nuis *nu, *se;       // DZ_NU_BLOCKS blocks of n (see dz_nu_block)
} dz_nuis_store;

// Blocks of the store: one per candidate (0 the base model), a scratch one
// (TB_EFFECT_COUNT), and the extended model's (DZ_NU_EXTENDED), which must
// not share the base model's when no listed effect leads the extension.
enum { DZ_NU_EXTENDED = TB_EFFECT_COUNT + 1, DZ_NU_BLOCKS };

// Block e's values and SEs (NULL when the store is empty).
dz_nuis *dz_nu_block(const dz_nuis_store *s, int e);
dz_nuis *dz_se_block(const dz_nuis_store *s, int e);
// Points p at block e, filled with a copy of `from`'s values.
void dz_nu_attach(const dz_nuis_store *s, int e, const dz_params *from, dz_params *p);
// Allocated only when some trial fits a nuisance; the starting values are the
// manifest's phase and the measured, estimated or rest initial velocities.
tb_status dz_nu_init(dz_nuis_store *s, const dz_campaign *c);
void dz_nu_free(dz_nuis_store *s);

// Whether every trial of idx fits its phase (then a constant phase lag of
// the tail is the same as a shift of every phase, and cannot be fitted).
bool dz_phases_all_free(const dz_campaign *c, const int *idx, int nidx);

// The base fit of the parameters d (np) on the training trials, with the
// phase multi-start on every trial when nuisances are fitted (nuisance.c).
int dz_fit_base(dz_campaign *c, const int *train, int ntrain, dz_params *base, int np, const dz_pdesc *d, int max_iter,
                dz_fit_result *fr);

// A fit of the base coefficients from several starts (fit, as dz_fit_base):
// q's own, and the same with an eighth of its lift slope. Lift and yaw drag
// trade against each other in a turn (a strong lift with a weak K_D, or the
// reverse, turn alike), and a fit stays in the valley it starts in. The
// lowest RSS is taken (into q, its nuisances and fr); start_rss[k] is each
// start's, *taken the one taken.
#define DZ_LIFT_STARTS 2
extern const double DZ_LIFT_FACTOR[DZ_LIFT_STARTS]; // of the lift slope at each start
typedef int (*dz_start_fit)(dz_campaign *c, const int *idx, int nidx, dz_params *q, int np, const dz_pdesc *d, int max_iter,
                            dz_fit_result *fr);
int dz_fit_lift_starts(dz_campaign *c, const int *idx, int nidx, dz_params *q, int np, const dz_pdesc *d, int max_iter,
                       dz_start_fit fit, dz_fit_result *fr, double *start_rss, int *taken);

// Where the nuisances come from (out->nu_phase, nu_start, priors), and the
// samples the glitch rejection discounted.
void dz_describe_nuisances(const dz_campaign *c, tb_discovery *out);
// Per-trial nuisances under the chosen model p, into out->trials[].
void dz_report_nuisances(const dz_campaign *c, const dz_params *p, tb_discovery *out);

#endif
