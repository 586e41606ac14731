/// \file batch.h
/// Batch processing of a campaign (interface of `tailbeat batch`): every
/// trial of a manifest is tracked (video sources) and its orbit analysed in
/// parallel worker processes; repetitions are aggregated into the Measured
/// summary CSV. Output directory layout:
///   OUTDIR/trials/ID.csv    one trial's figures and flags (one row)
///   OUTDIR/traj/ID.csv      the tracked trajectory (video sources; CSV sources calibrated by `calib`)
///   OUTDIR/overlay/ID.png   the tracker's overlay thumbnail (video sources)
///   OUTDIR/trials.csv       every trial (rows of the manifest order)
///   OUTDIR/summary.csv      one row per pattern group: mean and SD, and the
///                           SE of the mean (radius_se_m, period_se_s): the
///                           repetitions' SD / sqrt n from 4 repetitions on;
///                           with 2 or 3 that SD never below the trials' own
///                           orbit-fit SEs (root mean square); with 1 the
///                           trial's own SE
///   OUTDIR/errors.txt       the manifest rows skipped and the trials that failed
///   OUTDIR/traj-manifest.csv  a Trial manifest CSV of the trials analysed successfully,
///                           their analysed trajectories as sources (the input of
///                           `tailbeat discover OUTDIR`); columns trial, bias_deg, amp_deg,
///                           freq_hz, source, phase_deg (empty when the manifest gave none),
///                           t_start, group, kind
/// Every file is written to a temporary and renamed.
///
/// Columns of trials/ID.csv and trials.csv: trial, group, kind, bias_deg,
/// amp_deg, freq_hz, phase_deg, t_start (s, first tail beat), source, traj
/// (the trajectory analysed; relative to OUTDIR when inside it), overlay,
/// status (ok, failed, missing), message, radius_m, radius_se_m, period_s,
/// period_se_s, center_x, center_y (m), drift_vx, drift_vy (m/s),
/// drift_significant (0/1), revolutions (turns in the analysis window),
/// t_from, t_to (s, window), n_used, rms_residual_m, speed_mps, straight
/// (0/1), beta0_rad (cycle mean |beta|, when the trajectory has psi),
/// duration_s, valid_fraction, warning, method (from the orbit fit), steady
/// (1: a turning trial whose window covers min_revolutions; only these enter
/// the summary's radius and period). A per-trial file also has the metadata
/// `# settings:` (fingerprint of the trial's row and the options).
#ifndef TAILBEAT_BATCH_H
#define TAILBEAT_BATCH_H

#include <stdbool.h>

#include "tailbeat/campaign.h"
#include "tailbeat/orbit.h"
#include "tailbeat/video.h"

#ifdef __cplusplus
extern "C" {
#endif

/// Name of the trajectory manifest inside OUTDIR.
#define TB_BATCH_TRAJ_MANIFEST "traj-manifest.csv"

/// Options; start from tb_batch_opts_default().
typedef struct tb_batch_opts {
    int jobs;                 ///< worker processes (default 1)
    const char *only;         ///< run only this trial id (no aggregation); NULL: all
    bool force;               ///< re-run trials that are up to date
    bool aggregate;           ///< write trials.csv, summary.csv and traj-manifest.csv (default true)
    bool overlay;             ///< overlay thumbnails for video trials (default true)
    bool quiet;               ///< no per-trial progress on stderr
    double min_revolutions;   ///< a turning trial's radius and period enter the summary only when its
                              ///< analysis window (steady part, found by the orbit fit) covers this many
                              ///< turns (default 0.75)
    tb_orbit_opts orbit;      ///< orbit analysis (freq_hz is set per trial)
    tb_track_opts track;      ///< tracking (overlay_path is set per trial)
} tb_batch_opts;

tb_batch_opts tb_batch_opts_default(void);

/// What a run did.
typedef struct tb_batch_stats {
    int trials;               ///< usable trials in the manifest
    int bad_rows;             ///< manifest rows skipped (named on stderr and in errors.txt)
    int ran, skipped, failed; ///< trials run, up to date, failed
    int groups;               ///< rows of summary.csv
    double seconds;           ///< wall time
} tb_batch_stats;

/// Runs the batch. TB_OK when the manifest was read and the outputs written,
/// even when rows were skipped or trials failed (see stats); a manifest that
/// cannot be read, an unknown --only trial or an output directory that cannot
/// be written are errors.
tb_status tb_batch_run(const char *manifest, const char *outdir, const tb_batch_opts *o, tb_batch_stats *stats);

/// File-name form of a trial id (characters other than [A-Za-z0-9._-] become '_').
void tb_batch_trial_file(const char *id, char *out, size_t cap);

/// True when trial i of m cannot be run because its file name is that of an
/// earlier trial (e.g. "a/1" and "a_1"); `why` (may be NULL) gets the reason.
bool tb_batch_trial_clashes(const tb_manifest *m, size_t i, char *why, size_t cap);

/// Reads the trajectory CSV of a manifest row, as batch, discover and
/// identify fit use it: with a `calib`, the track's px, py are mapped to pool
/// x, y (tb_calib_apply(); a track that already has x, y is refused as
/// ambiguous). A video source is an error (track it first).
tb_status tb_trial_read_traj(const tb_trial *t, tb_traj *out);

#ifdef __cplusplus
}
#endif
#endif
