// The extension's shared state and its candidate steps (private to the
// extension: extend.c, resample.c, ext_steps.c). extend.c runs the step loop
// and the backward check, resample.c the stability folds, both on the
// candidates, fits and held-out errors of ext_steps.c.
#ifndef TB_EXTEND_INT_H
#define TB_EXTEND_INT_H

#include <stdbool.h>
#include <stddef.h>

#include "extend.h"
#include "scores.h"
#include "screen.h"

#define EXT_TOP 2          // screened listed effects refitted jointly at each step
#define EXT_TOP_TERMS 3    // screened library terms refitted jointly at each step
#define EXT_TOP_LAWS 2     // screened coefficient laws refitted jointly at each step (those a near miss at least)
#define EXT_SCREEN_ITER 6  // iterations of a screening fit (the candidate's own parameters only)
#define EXT_BLOWUP 100     // a warm start this many times the model's RMS is fitted from the model's start instead
#define EXT_SWAP_BEHIND 10 // a listed contender this many near ties (AICc) behind at its step is not tried in the final model
#define EXT_NEAR_MISS 10   // contenders in the resamples: p below this many thresholds and at least
                           // half the held-out gain required (others cannot win on less data)
#define EXT_MAX_CONT 4     // contenders per step kept for the resamples
#define EXT_MAX_FOLDS 6    // resamples at most (patterns are pooled into this many folds: the cost of
                           // the resampling grows with them, its stabilities barely)
#define EXT_FOLD_ITER 6    // iterations of a warm refit in a resample at most (from the optimum on all
                           // the data, to its convergence test; on the real trials 2 left 64 of 151
                           // such fits unconverged, 6 left 47 for 10 % more CPU time; one
                           // iteration lets a hidden step's stability fall)
#define EXT_FOLD_SCORE_ITER 4 // iterations of a resample's held-out nuisances (from the full-data model's)
#define EXT_FOLD_HOPELESS 100 // a contender this far behind the step's winner in AICc on a fold's own
                              // training trials (at both full-data fits, plus its own decrement) is not
                              // refitted there: a warm refit of EXT_FOLD_ITER moves an AICc by a few

// A candidate step: a listed effect, a library term (one more entry of
// p->fx.term[] whose coefficient is the free parameter), or a coefficient
// law (its slope p->law[coef][factor] the free parameter; laws.h).
typedef struct ext_cand {
    tb_step_kind kind;
    tb_effect_id effect;    // TB_STEP_EFFECT
    bool hold_last;         // TB_STEP_EFFECT: its last parameter held at its "off" value (dz_effect_hold_last)
    tb_term term;           // TB_STEP_TERM; term.coef: the start value
    int law_coef, law_factor; // TB_STEP_LAW
    double law_c1;          // TB_STEP_LAW: the slope's start value
    bool law_c0;            // TB_STEP_LAW on a coefficient the model holds: its c0 is fitted with c1
    double law_base;        // law_c0: the held value of the coefficient, put back when the law is taken off
    double scale;           // TB_STEP_TERM, TB_STEP_LAW: typical size of the coefficient
    char name[48];          // "current", "sway:v*abs(v)", "cd~amp"
} ext_cand;

// A model of the extension: the base model plus steps, as fitted.
typedef struct ext_model {
    int nsteps;
    ext_cand step[TB_MAX_STEPS];
    dz_params p;
    dz_fit_result fr;       // value/se/vif over the base coefficients then each step's parameters
    double heldout_rms_m;
    double refit_rms_m, forecast_rms_m; // the held-out score's parts (scores.h dz_fc_acc)
    double p_value;         // nested test of its last step against the model before it
    // Its own nuisances (values, then SEs; owned by the ext_run), as its fit
    // left them. The models share the nuisance arrays that p.nu points to:
    // a fit starts from its start model's snapshot, put back into them.
    // NULL: whatever the arrays hold.
    const dz_nuis *nu_snap;
} ext_model;

// State of one extension.
typedef struct ext_run {
    const dz_ext_ctx *x;
    tb_discovery *out;
    ext_model m[TB_MAX_STEPS + 1];   // m[k]: the model after k steps
    int nsteps;
    ext_model cont[TB_MAX_STEPS][EXT_MAX_CONT]; // contenders at each step (cont[k][0] the winner)
    int ncont[TB_MAX_STEPS];
    double alpha_step[TB_MAX_STEPS]; // Bonferroni threshold of each step
    int *idx_a, *idx_b;              // scratch index lists (c->n)
    char why_stop[256];
    dz_nuis **snap;                  // the models' nuisance snapshots (ext_model.nu_snap)
    int nsnap, capsnap;
    bool snap_nomem;                 // a snapshot could not be taken
    dz_fc_acc *fc_acc;               // while ext_heldout_error runs: the held-out scores' parts (scores.h)
    ext_cand fwd[TB_MAX_STEPS];      // the forward pass's steps, as taken (nfwd of them)
    int nfwd;
    tb_conf_member conf[TB_MAX_STEPS][TB_MAX_CONF]; // each forward step's model confidence set (nconf[k] members)
    int nconf[TB_MAX_STEPS];
} ext_run;


typedef struct screened {
    ext_cand k;
    double rss;
    dz_params p;             // the screening fit (a warm start for the joint one)
    const dz_nuis *nu_snap;  // and its nuisances
} screened;

// --- ext_steps.c: candidate steps ---
ext_cand ext_effect_cand(tb_effect_id e);
ext_cand ext_term_cand(const dz_term_rank *rk);
// A law from its linearised screening (rk: its slope and SE in coef_lin,
// se_lin); c0: the model holds the coefficient (at its value in p), and the
// law's fit frees it with the slope.
ext_cand ext_law_cand(int coef, int factor, const dz_term_rank *rk, const dz_params *p, bool c0);
int ext_cand_np(const ext_cand *k);
const char *ext_cand_name(const ext_cand *k);
bool ext_same_cand(const ext_cand *a, const ext_cand *b);
// A candidate's parameters at their start values, or at "off" (no effect).
void ext_cand_start(const ext_cand *k, dz_params *p);
void ext_cand_off(const ext_cand *k, dz_params *p);
// Free parameters of m: the fitted base coefficients and every step's.
int ext_model_np(const ext_run *r, const ext_model *m);
// AICc of a model of the extension (dz_aicc with its parameters counted).
double ext_aicc(const dz_fit_result *fr, double n_eff, int np);
// Whether step k is in model m.
bool ext_in_model(const ext_model *m, const ext_cand *k);
// m with step k added (not fitted).
ext_model ext_with_step(const ext_model *m, const ext_cand *k);

// --- ext_steps.c: fits and held-out errors ---
// Fits every free parameter of m on the trials idx, from m->p and m's own
// nuisances; m keeps a snapshot of the nuisances it ends with.
tb_status ext_fit_model(ext_run *r, ext_model *m, const int *idx, int nidx, int max_iter);
// A copy of p's nuisances (values then SEs; NULL without them), and back.
dz_nuis *ext_nu_save(const dz_params *p, size_t n, tb_status *st);
void ext_nu_restore(const dz_params *p, const dz_nuis *keep, size_t n);
// Snapshots of the shared nuisance arrays (owned by r), and their use.
const dz_nuis *ext_snap_take(ext_run *r, const dz_params *p);
void ext_snap_use(const ext_run *r, const ext_model *m);

// Whether the extension's fits hold part of an identified body (a robot of
// unknown mass: a coefficient the identification determined that they do
// not free): their SEs are then conditional on it.
bool ext_body_held(const ext_run *r);

// The SEs of m's free parameters (model_desc's order) into se: with the
// identified body uncertain, where the fits hold it (ext_body_held); else
// the fit's own. The shared nuisances are left as they were.
tb_status ext_se_with_body(ext_run *r, const ext_model *m, double *se);
void ext_snap_free(ext_run *r);
// Squared 2-D error of p on held-out trials, their nuisances refitted first.
tb_status ext_heldout_on(ext_run *r, const dz_params *p, const int *idx, int nidx, int max_iter, double *ss, size_t *n,
                         ext_model *own);
// m->heldout_rms_m: on the test trials, or by leave-one-pattern-out refits.
tb_status ext_heldout_error(ext_run *r, ext_model *m);

// --- ext_steps.c: screening ---
// The candidate steps (listed effects) that m does not hold yet.
int ext_list_candidates(const ext_run *r, const ext_model *m, ext_cand *out);
// Each candidate's own parameters fitted about m, ranked by RSS.
tb_status ext_screen(ext_run *r, const ext_model *m, screened *s, int n, const char *stage);
// A screened candidate refitted with everything, scored and tested (threshold thr).
tb_status ext_try_candidate(ext_run *r, const ext_model *m, const screened *sc, double thr, const char *stage,
                            ext_model *e, bool *pass);

// A candidate's fit that stopped short of converging, fitted on for up to
// max_iter (tb_discover_opts) more iterations and judged again (ext_try_candidate's
// tests): for the fits a step's choice rests on (extend.c, settle_step).
tb_status ext_settle_candidate(ext_run *r, const ext_model *m, const screened *sc, double thr, const char *stage,
                               ext_model *e, bool *pass);
// The term library that discovery screens (the options' or tb_term_library).
int ext_term_library(const dz_ext_ctx *x, tb_term *lib);
// The library's best terms about m, screened (*nlib_out: terms tried).
tb_status ext_screen_terms(ext_run *r, const ext_model *m, screened *s, int *n, int *nlib_out, const char *stage);

// The coefficient laws screened by the linearised fit about m (screen.h
// dz_screen_laws): the best EXT_TOP_LAWS not yet in it whose linearised test
// is a near miss at thr or better (*nlaw_out: laws tried, for the Bonferroni count).
tb_status ext_screen_laws(ext_run *r, const ext_model *m, screened *s, int *n, int *nlaw_out, double thr_wo_laws,
                          const char *stage);
// Whether the law's coefficient stays positive over the trials (why: the reason when not).
bool ext_law_physical(const ext_run *r, const ext_cand *k, const dz_params *p, char *why, size_t cap);
// Whether step k's parameters in p are inside their physical range: a listed
// effect's (dz_effect_physical), a law's (ext_law_physical); a term has none.
bool ext_step_physical(const ext_run *r, const ext_cand *k, const dz_params *p, char *why, size_t cap);

// --- resample.c ---
// Each step's stability over leave-patterns-out resamples (and, with
// fold_answers, each resample's leading cause in out->leading_by_subset).
tb_status ext_resample_stability(ext_run *r, bool fold_answers);

#endif
