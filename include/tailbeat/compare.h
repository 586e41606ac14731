/// \file compare.h
/// Model against experiment: for every measured pattern the model variants
/// fixed_beta (Sec 3.2), adapted_beta ((29)-(30) with lift (20)), fixed_bias
/// (lift (31), Sec 4.2) and adapted_bias (lift (31) with its own adaptation
/// law identified from the data), with errors per pattern, per sweep (bias,
/// amplitude, frequency) and overall; and forward swimming from rest (Fig 11)
/// against measured trajectories. Interface of `tailbeat compare`.
#ifndef TAILBEAT_COMPARE_H
#define TAILBEAT_COMPARE_H

#include <stdbool.h>
#include <stdio.h>

#include "tailbeat/campaign.h"
#include "tailbeat/identify.h"

#ifdef __cplusplus
extern "C" {
#endif

/// Reads a Measured summary CSV, or OUTDIR/summary.csv when `path` is a
/// batch output directory.
tb_status tb_summary_load(const char *path, tb_summary *out);

/// The three sweeps of a campaign (paper Figs 4-6): the reference pattern is
/// the turning pattern that shares two of its three settings with the most
/// other rows (bias 20 deg, 15 deg, 0.9 Hz in the paper).
enum { TB_IN_SWEEP_BIAS = 1, TB_IN_SWEEP_AMP = 2, TB_IN_SWEEP_FREQ = 4 };
typedef struct tb_sweeps {
    double ref_bias_deg, ref_amp_deg, ref_freq_hz;
    int ref_row;                 ///< index of the reference row, -1 when there is none
} tb_sweeps;

/// Finds the reference pattern. TB_ERR_INPUT when no row turns.
tb_status tb_sweeps_find(const tb_summary *s, tb_sweeps *out);
/// Bit set of the sweeps (TB_IN_SWEEP_*) a pattern belongs to.
unsigned tb_sweeps_of(const tb_sweeps *sw, double bias_deg, double amp_deg, double freq_hz);

enum { TB_VAR_FIXED_BETA, TB_VAR_ADAPTED_BETA, TB_VAR_FIXED_BIAS, TB_VAR_ADAPTED_BIAS, TB_NVARIANT };
/// "fixed_beta", "adapted_beta", "fixed_bias", "adapted_bias".
const char *tb_variant_name(int v);
/// Model options of variant v (drag law and lift form) on top of `base`.
tb_model_opts tb_variant_opts(int v, const tb_model_opts *base);

/// Options; start from tb_compare_opts_default().
typedef struct tb_compare_opts {
    tb_robot robot;              ///< coefficients of every variant (default: the paper's)
    tb_model_opts model;         ///< body motion and effects shared by the variants
    bool identify_bias_law;      ///< identify adapted_bias from the data (default true)
    int n_adapt_bias;            ///< biases used for that law; 0: every bias of the bias sweep
    double adapt_bias_deg[32];
    int curve_points;            ///< model-curve points per sweep for plots (default 13; 0: none)
    double rtol;                 ///< steady-state integrator tolerance (default 1e-9)
    tb_align align;              ///< forward trials without heading (default TB_ALIGN_PATH)
} tb_compare_opts;

tb_compare_opts tb_compare_opts_default(void);

/// One pattern under one variant.
typedef struct tb_compare_row {
    double bias_deg, amp_deg, freq_hz;
    int n;                                   ///< repetitions measured
    double radius_m, radius_sd_m, period_s, period_sd_s; ///< measured (NaN radius: straight)
    double radius_model_m, period_model_s;   ///< NaN when the model swims straight or fails
    double radius_err_m, radius_rel, period_err_s, period_rel; ///< model - measured (rel: / measured)
    unsigned sweeps;                         ///< TB_IN_SWEEP_* bits
    char note[128];                          ///< why a prediction is missing
} tb_compare_row;

/// A model curve over one sweep (for the figures).
typedef struct tb_compare_curve {
    int n;
    double x[64], radius_m[64], period_s[64];
} tb_compare_curve;

typedef struct tb_compare_variant {
    bool present;                ///< false: could not be set up (see note)
    char note[256];
    tb_model_opts opts;
    tb_robot robot;
    size_t n;
    tb_compare_row *rows;
    double rms_radius_rel, rms_period_rel, rms_rel;   ///< over every pattern with a measurement
    double sweep_rms_radius_rel[3], sweep_rms_period_rel[3], sweep_rms_rel[3]; ///< bias, amp, freq
    int sweep_n[3];
    tb_compare_curve curve[3];   ///< model over the bias, amplitude and frequency sweeps
} tb_compare_variant;

/// Forward swimming from rest against one measured trajectory (Fig 11).
typedef struct tb_forward_cmp {
    char trial[128];
    size_t n;                    ///< samples (of the measured trajectory window)
    double *t, *x, *y;           ///< measured, time from the first tail beat
    double *xm[TB_NVARIANT], *ym[TB_NVARIANT], *err[TB_NVARIANT]; ///< model and |error| (NULL: variant absent)
    double rms_m[TB_NVARIANT];   ///< RMS position error over the window
    double final_err_m[TB_NVARIANT];
} tb_forward_cmp;

typedef struct tb_compare {
    tb_sweeps sw;
    tb_compare_variant v[TB_NVARIANT];
    int best;                    ///< variant with the lowest rms_rel (-1: none)
    int best_forward;            ///< variant with the lowest mean forward RMS position error (-1: none)
    int nbias_table;
    tb_adapt_row bias_table[32]; ///< per-bias C_D, K_D with lift (31) (Sec 4.2)
    tb_adapt_law bias_law;       ///< adapted_bias's law
    size_t nfw;
    tb_forward_cmp *fw;
} tb_compare;

/// Forward trajectory to compare: the trajectory, its pattern and trial name.
typedef struct tb_forward_input {
    tb_target_traj target;
    const char *trial;
} tb_forward_input;

/// A set of forward trials (owning their trajectories).
typedef struct tb_forward_set {
    size_t n;
    tb_traj **traj;
    tb_forward_input *in;    ///< in[k].target.traj == traj[k]; in[k].trial owned
} tb_forward_set;

/// Adds a trajectory CSV; the pattern comes from its metadata (bias_deg,
/// amp_deg, freq_hz, phase_deg), the first tail beat from `t_start_s` or,
/// when NaN, from its `t_start` metadata (default 0).
tb_status tb_forward_set_add(tb_forward_set *s, const char *traj_path, const char *trial, double t_start_s);
/// Adds the trials of a batch output directory (trials.csv rows with status
/// ok; only those of kind forward when `forward_only`); none when there is
/// no trials.csv.
tb_status tb_forward_set_add_batch(tb_forward_set *s, const char *outdir, bool forward_only);
void tb_forward_set_free(tb_forward_set *s);

/// Runs every variant on every pattern of `s` and on the forward trials.
tb_status tb_compare_run(const tb_summary *s, const tb_forward_input *fw, size_t nfw, const tb_compare_opts *o,
                         tb_compare *out);
void tb_compare_free(tb_compare *c);

/// Writes the comparison as JSON (docs/formats.md `tailbeat compare` contract, extended).
void tb_compare_write_json(const tb_compare *c, FILE *f);

/// Writes into `dir`: compare.json, compare.csv (one row per variant and
/// pattern), sweeps.csv (RMS per sweep), forward.csv, and SVG figures in the
/// style of the paper (radius_bias.svg, period_bias.svg, ..._amp, ..._freq
/// with every variant's curve and the measured mean with SD bars;
/// radius_bias_VARIANT.svg, period_bias_VARIANT.svg one variant each, as the
/// paper's Figs 4, 10, 12, 13;
/// forward_x.svg, forward_y.svg, forward_path.svg, forward_err.svg).
tb_status tb_compare_save(const tb_compare *c, const char *dir);

#ifdef __cplusplus
}
#endif
#endif
