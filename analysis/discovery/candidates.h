// The leading step of discovery (private to analysis/): the base model and
// every listed effect fitted with it, scored and selected.
#ifndef TB_CANDIDATES_H
#define TB_CANDIDATES_H

#include "run.h"

// The base model: C_D, K_D, C_Lbeta (and the tail depth) fitted to the
// training trials, or the robot's coefficients as given.
tb_status dz_fit_base_model(discovery_run *r);
// Every candidate the options allow and the design can reveal, fitted with
// the base coefficients on the training trials.
tb_status dz_fit_candidates(discovery_run *r);
// Held-out RMS error of every fitted candidate.
tb_status dz_heldout_errors(discovery_run *r);
// AICc, BIC, the nested F and likelihood-ratio tests, the held-out reduction.
void dz_score_candidates(discovery_run *r);
// The supported candidates the leading step's choice rests on, fitted on
// where they stopped short of converging (up to max_iter more iterations)
// and scored again: each whose AICc, less its own and the best supported
// one's remaining decrements, lies within the margin (daicc_indist) of the
// best's (dz_within_reach), as a later step's candidates are (extend.c).
tb_status dz_settle_candidates(discovery_run *r);
// Names the supported candidate with the best AICc, and the indistinguishable.
void dz_select_effect(discovery_run *r);

#endif
