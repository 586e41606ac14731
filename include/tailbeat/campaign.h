/// \file campaign.h
/// A campaign of trials: the Trial manifest CSV and the Measured summary CSV
/// of shared/formats.md.
#ifndef TAILBEAT_CAMPAIGN_H
#define TAILBEAT_CAMPAIGN_H

#include <stdbool.h>
#include <stddef.h>
#include <stdio.h>

#include "tailbeat/status.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef enum tb_trial_kind { TB_TRIAL_TURN, TB_TRIAL_FORWARD } tb_trial_kind;

/// How a trial's recording begins (manifest column `start`).
typedef enum tb_trial_start {
    TB_START_UNKNOWN,      ///< not given: decided from the track (the speed over its first tail beat)
    TB_START_REST,         ///< the robot and its servo at rest when the command begins at t_start
    TB_START_MOVING        ///< the recording begins while the robot already swims
} tb_trial_start;

/// One manifest row.
typedef struct tb_trial {
    char id[128];          ///< unique trial id
    double bias_deg, amp_deg, freq_hz, phase_deg;
    bool phase_given;      ///< the row gives phase_deg (else 0, and discovery fits it per trial)
    double t_start_s;      ///< when the tail starts beating (default 0)
    char source[4096];     ///< video or trajectory CSV, resolved against the manifest's folder
    char calib[4096];      ///< calibration file, resolved; "" when none
    char group[128];       ///< repetition group (default "b<bias>_a<amp>_f<freq>")
    tb_trial_kind kind;    ///< turn or forward (default: forward when bias is 0)
    tb_trial_start start;  ///< rest, moving, or unknown (column absent or empty)
    bool is_video;         ///< source is a video (not a .csv)
    int line;              ///< line in the manifest
} tb_trial;

/// A manifest: the rows that could be used, and the problems with the others.
typedef struct tb_manifest {
    char path[4096];
    size_t n;
    tb_trial *trials;
    bool robot_unknown;    ///< metadata line `# robot: unknown`: the robot's masses are not known
    int nerr;              ///< rows skipped (each with its reason in errors)
    char **errors;         ///< "manifest.csv:7: trial 'b20r3': source 'x.mp4' not found"
} tb_manifest;

/// Reads a manifest. Rows with missing files, duplicate ids, non-numeric
/// values or patterns outside the model's range are skipped and listed in
/// errors (never dropped silently); unknown columns and a missing required
/// column are a whole-file error. Returns TB_OK when the file was read, even
/// with skipped rows (check nerr).
tb_status tb_manifest_read(const char *path, tb_manifest *out);
void tb_manifest_free(tb_manifest *m);

/// One row of the Measured summary CSV (one tail-beat pattern).
typedef struct tb_summary_row {
    double bias_deg, amp_deg, freq_hz;
    int n;                         ///< repetitions
    double radius_m, radius_sd_m;  ///< NaN radius for straight swimming
    double period_s, period_sd_s;
    double speed_mps, beta0_rad;   ///< optional (NaN when absent)
    char group[128];               ///< optional `group` column
} tb_summary_row;

typedef struct tb_summary {
    size_t n;
    tb_summary_row *rows;
} tb_summary;

/// Reads a Measured summary CSV; errors name the file, line and column.
tb_status tb_summary_read(const char *path, tb_summary *out);
/// As tb_summary_read(); with allow_empty a file with a header and no rows
/// (a batch in which every trial failed) is read as zero rows, not an error.
tb_status tb_summary_read_ex(const char *path, bool allow_empty, tb_summary *out);
/// Writes one (header + rows).
void tb_summary_write(FILE *f, const tb_summary *s);
tb_status tb_summary_save(const char *path, const tb_summary *s);
void tb_summary_free(tb_summary *s);

#ifdef __cplusplus
}
#endif
#endif
