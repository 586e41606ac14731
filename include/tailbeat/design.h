/// \file design.h
/// The trials to run next (tailbeat design; docs/formats.md "Planned trials
/// CSV"): what a discovery leaves open, and the trials that would settle it.
///
/// Two kinds of open question. Candidates the campaign cannot tell apart
/// (indistinguishable, or significant ones within the AICc margin of each
/// other, or a subset naming another cause than the whole set): the plan
/// maximises the predicted difference between the competing fitted models'
/// tracks, relative to the noise and summed over the planned trials
/// (T-optimal design). A candidate that is significant but not confirmed
/// held out: the plan maximises the information on its parameters (D-optimal
/// design), which sets the power of its test. Each planned trial's track is
/// simulated under every competing model, and the part of a difference that
/// the per-trial nuisances of a refit (pose, phase, and for a trial recorded
/// in motion its starting velocities) can absorb is projected out first.
#ifndef TAILBEAT_DESIGN_H
#define TAILBEAT_DESIGN_H

#include <stdbool.h>
#include <stdio.h>

#include "tailbeat/campaign.h"
#include "tailbeat/discover.h"
#include "tailbeat/effect.h"
#include "tailbeat/status.h"

#ifdef __cplusplus
extern "C" {
#endif

#define TB_DESIGN_MAXQ 8    ///< open questions a plan serves at most
#define TB_DESIGN_MAXN 64   ///< trials a plan holds at most

/// Options; start from tb_design_opts_default().
typedef struct tb_design_opts {
    int n;                     ///< trials to plan (default 8)
    int reps;                  ///< repetitions of each planned setting (default 2: hold-out by repetition can then
                               ///< hold one out)
    double max_duration_s;     ///< recorded length of a planned trial (default 30 s)
    double record_from_s;      ///< a trial recorded in motion starts this long after the command (default 10 s)
    /// Pattern ranges (bias_deg, amp_deg, freq_hz); NaN: the manifest's range.
    double lo[3], hi[3];
    int grid[3];               ///< grid points per factor (default 5 biases, 3 amplitudes, 3 frequencies)
    double alpha;              ///< family-wise significance level of the tests (default 0.01, as discover's)
    double daicc_indist;       ///< AICc margin within which candidates are indistinguishable (default 6)
    double min_gain_pct;       ///< held-out reduction that confirms an effect (default 1 %, as discover's)
    int threads;               ///< worker threads (default 2)
    /// Competitors to tell apart instead of what the discovery leaves open (0: none): the first against each of
    /// the others, each a listed effect (as the discovery fitted it) or a term EQ:TERM, fitted alone on the base
    /// model of the whole set by a side discovery with the options `fit` (borrowed; NULL: the defaults).
    int ncompete;
    char compete[TB_DESIGN_MAXQ][64];
    const tb_discover_opts *fit;
} tb_design_opts;

tb_design_opts tb_design_opts_default(void);

/// What the plan is for.
typedef enum tb_design_kind {
    TB_DESIGN_SEPARATE,        ///< tell effect a from effect b (T-optimal)
    TB_DESIGN_CONFIRM          ///< confirm effect a: its parameters (D-optimal)
} tb_design_kind;

/// One open question and its test's predicted power.
typedef struct tb_design_question {
    tb_design_kind kind;
    tb_effect_id a, b;         ///< SEPARATE: a against b; CONFIRM: a (b none)
    char name[64];             ///< "tail_flex vs servo_lag", "aoa_drag"
    char why[256];             ///< what the campaign left open
    int df;                    ///< degrees of freedom of the test statistic
    double threshold;          ///< its critical value (chi-square quantile or AICc margin)
    double lambda0, lambda;    ///< noncentrality: the campaign alone, the campaign with the whole plan
    double power0, power;      ///< power of the test: the campaign alone, with the whole plan
    /// CONFIRM: the held-out reduction against the base model (%), the campaign's and predicted with the plan
    /// (the last repetition of each planned setting held out); NaN for a separation.
    double heldout_pct0, heldout_pct;
} tb_design_question;

/// One planned trial (a row of the Planned trials CSV).
typedef struct tb_planned_trial {
    char id[64];
    char group[64];            ///< the setting's repetition group ("" when read from a file without one)
    double bias_deg, amp_deg, freq_hz;
    double record_from_s;      ///< s after the command begins at which the recording starts (0: from rest)
    double duration_s;         ///< recorded length (s)
    char reason[160];          ///< what the trial separates or confirms
    double power;              ///< the served test's power with the campaign and the plan up to this trial (NaN: unknown)
    double q_power[TB_DESIGN_MAXQ]; ///< every question's power, the same way
    double q_alone[TB_DESIGN_MAXQ]; ///< every question's noncentrality from this trial alone
    int line;                  ///< line in the file it was read from (0: planned)
} tb_planned_trial;

/// A plan: the open questions and the trials that serve them.
typedef struct tb_plan {
    int nq;
    tb_design_question q[TB_DESIGN_MAXQ];
    int n;
    tb_planned_trial trial[TB_DESIGN_MAXN];
    char message[512];         ///< in words: what is open, or that nothing is
    char skipped[512];         ///< open questions the plan cannot serve (a term's, a law's), and why
    double noise_m;            ///< residual SD per coordinate the powers assume (m)
    double eff_ratio;          ///< effective independent residuals per residual (autocorrelation)
    double fps;                ///< samples per recorded second assumed
    int candidates;            ///< candidate trials scored
    long simulations;
    double elapsed_s;
    char method[640];          ///< how the powers are computed
} tb_plan;

/// Plans the trials to run next from a discovery `d` of `man` (tb_discover
/// with any options; its candidates' fits are the competing models). An
/// empty plan (n 0) with the message saying so when nothing is open.
tb_status tb_design_plan(const tb_manifest *man, const tb_discovery *d, const tb_design_opts *o, tb_plan *out);

/// Reads back from a discover JSON (tailbeat discover --json) what
/// tb_design_plan needs: the candidates, indistinguishable, the subsets'
/// answers, the data summary, the trials' hold-out and phases, and the robot
/// the fits describe (an unknown robot's identified body over `robot`, the
/// variant from the base model's description); the trials' samples at `fps`
/// (0: 30). Free with tb_discovery_free(). Errors name the file.
tb_status tb_design_read_discovery(const char *path, const tb_robot *robot, double fps, tb_discovery *d);

/// Writes the plan as a Planned trials CSV (atomically).
tb_status tb_plan_write_csv(const char *path, const tb_plan *p);
/// The plan in words: the open questions, then each trial with its reason
/// and the predicted power of every question.
void tb_plan_write_text(FILE *f, const tb_plan *p);
/// The plan as one JSON object.
void tb_plan_write_json(FILE *f, const tb_plan *p);

/// Reads a Planned trials CSV: *rows (free()) receives *n trials. Missing
/// required columns, bad numbers, patterns outside the model's range, a
/// duration outside [1, 600] s or a negative record_from_s are errors naming
/// the file and line.
tb_status tb_plan_read(const char *path, tb_planned_trial **rows, int *n);

#ifdef __cplusplus
}
#endif
#endif
