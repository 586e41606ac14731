// Compositional extension of the model (private to analysis/): after the
// leading effect, further steps fitted together with the steps already taken
// and the base coefficients, each added only when it passes the same tests as
// the leading one (nested F test with the effective sample size, Bonferroni
// over the step's candidates, held-out gain); then a backward check drops any
// step that no longer helps once the later ones are in; then the selection is
// repeated on leave-one-pattern-out resamples (warm starts, few iterations)
// for each step's stability.
#ifndef TB_EXTEND_H
#define TB_EXTEND_H

#include <stdbool.h>

#include "progress.h"
#include "scores.h"
#include "tailbeat/discover.h"
#include "trajfit.h"

// What the extension needs from the leading-step discovery.
typedef struct dz_ext_ctx {
    dz_campaign *c;
    const tb_manifest *man;
    const tb_discover_opts *o;
    const int *train, *test;   // trial indices into c->tr
    int ntrain, ntest;
    bool by_pattern;           // no test trials: held-out errors by leave-one-pattern-out refits
    int nb;                    // fitted base coefficients
    bool law_held[DZ_LAW_COEFS]; // with nb 0 (the body held): the base coefficients (cd, kd, cl_beta,
                               // tail_depth) a law may still be on, its c0 fitted with its slope: those
                               // an unknown robot's identification determines
    int nfit;                  // candidates fitted at the leading step (its Bonferroni count)
    const dz_params *fitted;   // [TB_EFFECT_COUNT]: fitted[0] the base model, fitted[e] base + e
    const int *nfixed;         // [TB_EFFECT_COUNT]: the leading step's fit of e held its last parameter (1)
    dz_progress *pg;
    dz_nuis *final_nu, *final_nu_se; // c->n each: the extended model's own nuisances (NULL: none fitted)
} dz_ext_ctx;

// Builds out->steps (from out->effect and out->cand[], which tb_discover has
// scored), their stability, and the leave-one-pattern-out answers for the
// leading cause (appended to out->leading_by_subset when `fold_answers`).
// *final receives the extended model's parameters.
int dz_extend(const dz_ext_ctx *x, tb_discovery *out, bool fold_answers, dz_params *final);

#endif
