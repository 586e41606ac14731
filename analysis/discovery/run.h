// The state one discovery's stages share (private to analysis/): the
// options it reads, the loaded campaign, the split, and the fitted models.
// discover.c runs the stages in order; trials.c and candidates.c hold them.
#ifndef TB_RUN_H
#define TB_RUN_H

#include "nuisance.h"
#include "progress.h"
#include "tailbeat/discover.h"
#include "trajfit.h"

typedef struct discovery_run {
    const tb_manifest *man;
    const tb_discover_opts *o;         // the options, read where needed (borrowed for the run)
    tb_discovery *out;
    dz_campaign c;
    tb_holdout_mode mode;
    bool rep_fallback;                 // hold-out by repetition asked, but no pattern is repeated
    int *train, *test;                 // trial indices (c.tr)
    int ntrain, ntest;
    int nb;                            // fitted base parameters (0, 3 or 4)
    int nfit;                          // candidates fitted (the Bonferroni count)
    dz_params nominal;                 // the robot's own coefficients, no effect
    dz_params fitted[TB_EFFECT_COUNT]; // fitted[0]: the base model
    dz_params extended;                // the extended model (every step)
    dz_nuis_store nus;                 // per-candidate per-trial nuisances (empty when none is fitted)
    int nfixed[TB_EFFECT_COUNT];       // effect parameters held fixed (tail_flex's lag with every phase fitted)
    dz_progress pg;
    double t0;
} discovery_run;

// --- stages of trials.c ---
// Reads every trial (of the subset, if one is set) and numbers the groups
// (patterns) in order of appearance.
tb_status dz_load_campaign(discovery_run *r);
// Marks the held-out trials, fills the index lists and the data summary.
tb_status dz_choose_heldout(discovery_run *r);
// Refuses a campaign too small for the parameters of the largest model of
// the leading step.
tb_status dz_check_campaign_size(discovery_run *r);

#endif
