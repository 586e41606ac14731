/// \file synth.h
/// Synthetic campaigns with hidden effects (labelled synthetic), the test
/// bench of model discovery.
#ifndef TAILBEAT_SYNTH_H
#define TAILBEAT_SYNTH_H

#include <stdbool.h>

#include "tailbeat/effect.h"
#include "tailbeat/model.h"
#include "tailbeat/robot.h"
#include "tailbeat/status.h"

#ifdef __cplusplus
extern "C" {
#endif

/// Synthetic campaign designs.
typedef enum tb_synth_design {
    TB_SYNTH_FULL,        ///< both turn directions, forward swimming, 3 frequencies, 3 amplitudes
    TB_SYNTH_POSITIVE,    ///< positive biases only, no forward swimming
    TB_SYNTH_SINGLE_FREQ  ///< like FULL at one frequency (1 Hz)
} tb_synth_design;

/// Columns a synthetic trajectory file holds.
typedef enum tb_synth_columns {
    TB_SYNTH_XY,          ///< t, x, y, ok (tracked positions only)
    TB_SYNTH_BODY         ///< also psi, u, v, r (measured body state, with noise; u, v over ground in body axes)
} tb_synth_columns;

/// A hidden coefficient law (docs/formats.md, steps of kind law): base
/// coefficient `coef` (0 C_D, 1 K_D, 2 C_Lbeta, 3 the tail's depth; the
/// ones the model variant reads) plus c1 times the trial's factor `factor`
/// (0 |bias|, 1 bias^2, 2 amp, 3 amp^2, in rad; 4 freq, in Hz).
typedef struct tb_synth_law {
    int coef, factor;
    double c1;
} tb_synth_law;

#define TB_SYNTH_MAX_LAWS 4

/// Parses COEF:FACTOR=C1 (cd:amp=0.3, kd:freq=-1e-4; COEF cd, kd, cl_beta, tail_depth; FACTOR abs(bias), bias^2,
/// amp, amp^2, freq); TB_ERR_INPUT with the reason when it is not one.
tb_status tb_synth_law_parse(const char *spec, tb_synth_law *out);

/// Generator options; start from tb_synth_opts_default().
typedef struct tb_synth_opts {
    tb_effect_id effect;       ///< hidden effect (TB_EFFECT_NONE: none)
    int nmore;                 ///< further hidden effects, on top of `effect` (default 0)
    tb_effect_id more[TB_EFFECT_COUNT - 2]; ///< their parameters are drawn from the seed after the first's
    bool params_given;         ///< use `params` instead of drawing them from the seed
    double params[TB_EFFECT_MAX_PARAMS];
    unsigned long long seed;
    tb_synth_design design;
    int reps;                  ///< repetitions per pattern (default 2)
    double duration_s;         ///< recorded seconds after t_start (default 15)
    double fps;                ///< samples per recorded second (default 30)
    double noise_m;            ///< tracking noise per coordinate, SD (default 2.5 mm)
    double missing_frac;       ///< fraction of missing frames, in bursts (default 0.03)
    double base_jitter;        ///< truth's C_D, K_D, C_Lbeta drawn within +- this fraction (default 0.1)
    int npatterns;             ///< use the first n patterns of the design (0: all)
    tb_robot robot;
    tb_model_opts model;       ///< the model variant that makes the trials (drag, lift, body motion; default
                               ///< tb_model_opts_default(); the hidden effects go into its fx)
    int nterms;                ///< hidden open-library terms, with their coefficients (terms.h)
    tb_term term[TB_MAX_TERMS];
    /// Real-shaped trials (window_len_s > 0): each trial runs from rest at
    /// t = 0 with a random phase for `duration_s`, and only the window
    /// [t0, t0 + window_len_s] is written, t0 drawn per trial in
    /// [window_t0_min_s, window_t0_max_s] (on the frame grid); t_start = t0.
    double window_t0_min_s, window_t0_max_s, window_len_s;
    bool no_phase;             ///< the manifest and the files give no phase_deg (default false)
    tb_synth_columns columns;  ///< written columns (default TB_SYNTH_XY)
    double glitch_frac;        ///< fraction of samples displaced by 3-10 cm tracking glitches (default 0)
    /// Planned trials (tailbeat synth --design FILE, design.h): exactly these trials instead of the design's
    /// patterns and repetitions, with the same truth as the seed's campaign (the effect's parameters and the base
    /// coefficients are drawn first, alike); a trial with record_from_s 0 starts from rest, one with
    /// record_from_s > 0 is recorded from then on after a run-up from rest. nplan 0: none (borrowed).
    int nplan;
    const struct tb_planned_trial *plan;
    char plan_name[256];       ///< the plan's file, for truth.json
    int nlaws;                 ///< hidden coefficient laws (default 0), on top of the effects and terms
    tb_synth_law law[TB_SYNTH_MAX_LAWS];
} tb_synth_opts;

tb_synth_opts tb_synth_opts_default(void);

/// The hidden truth of a synthetic campaign (written to truth.json).
typedef struct tb_synth_truth {
    tb_effect_id effect;
    double params[TB_EFFECT_MAX_PARAMS];
    double cd, kd_kgm2, cl_beta; ///< the base coefficients the model variant reads (C'_D0, K'_D0 under adapted drag)
    int n_trials;
} tb_synth_truth;

/// Writes DIR/manifest.csv, DIR/trials/<id>.csv (labelled `# synthetic: true`)
/// and the truth in DIR/truth.json, which discovery never reads.
tb_status tb_synth_campaign(const char *dir, const tb_synth_opts *o, tb_synth_truth *truth);

#ifdef __cplusplus
}
#endif
#endif
