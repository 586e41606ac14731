/// \file traj.h
/// A trajectory: one trial's samples in the Trajectory CSV format of
/// docs/formats.md (t, x, y required; the other columns optional).
#ifndef TAILBEAT_TRAJ_H
#define TAILBEAT_TRAJ_H

#include <stddef.h>
#include <stdio.h>

#include "tailbeat/status.h"

#ifdef __cplusplus
extern "C" {
#endif

#define TB_TRAJ_MAX_META 48

/// Column identifiers, in the order they are written.
typedef enum tb_col {
    TB_COL_T, TB_COL_X, TB_COL_Y, TB_COL_PSI, TB_COL_U, TB_COL_V, TB_COL_R,
    TB_COL_ALPHA, TB_COL_BETA, TB_COL_FHX, TB_COL_FHY, TB_COL_MHZ,
    TB_COL_PX, TB_COL_PY, TB_COL_OK, TB_COL_AREA_PX, TB_COL_PEAK,
    TB_NCOL
} tb_col;

/// Samples of one trial. Every column is an array of `n` doubles, or NULL
/// when the trial does not have it. Missing values are NaN; `ok` holds 1 or 0
/// (a frame whose target was not found has ok = 0 and NaN x, y).
typedef struct tb_traj {
    size_t n;          ///< number of samples
    size_t cap;        ///< allocated samples per column
    double *col[TB_NCOL];
    int nmeta;         ///< metadata lines (`# key: value`), in file order
    char *meta_key[TB_TRAJ_MAX_META];
    char *meta_val[TB_TRAJ_MAX_META];
} tb_traj;

/// Name of a column as written in CSV ("t", "x", "alpha", "area_px", ...).
const char *tb_col_name(tb_col c);

/// Initialises an empty trajectory that has the columns in `mask`
/// (bit 1<<TB_COL_x for each); t, x, y are always present.
tb_status tb_traj_init(tb_traj *tr, unsigned mask);
/// Frees the columns and metadata; accepts NULL; leaves `tr` empty.
void tb_traj_free(tb_traj *tr);
/// Ensures room for `n` samples.
tb_status tb_traj_reserve(tb_traj *tr, size_t n);
/// Appends one sample: `row` holds TB_NCOL values indexed by tb_col (values
/// for absent columns are ignored).
tb_status tb_traj_push(tb_traj *tr, const double row[TB_NCOL]);
/// Adds a column (filled with NaN) if absent.
tb_status tb_traj_add_col(tb_traj *tr, tb_col c);
/// True when sample i has a position (ok != 0 and finite x, y). An
/// uncalibrated track has ok = 1 with px, py but no x, y: not valid here.
int tb_traj_valid(const tb_traj *tr, size_t i);

/// Sets (or replaces) a metadata value; `val` is copied.
tb_status tb_traj_set_meta(tb_traj *tr, const char *key, const char *val);
/// Sets a numeric metadata value, printed with %.17g.
tb_status tb_traj_set_meta_num(tb_traj *tr, const char *key, double val);
/// A metadata value, or NULL when absent.
const char *tb_traj_meta(const tb_traj *tr, const char *key);
/// A numeric metadata value, or `fallback` when absent. A value that is
/// present but not a number is an error (message names the key).
tb_status tb_traj_meta_num(const tb_traj *tr, const char *key, double fallback, double *out);

/// Reads a Trajectory CSV. Unknown columns are ignored (listed in no error);
/// missing t, x or y, non-numeric values, and non-increasing or duplicate
/// times are errors naming the file and line.
tb_status tb_traj_read(const char *path, tb_traj *out);
/// As tb_traj_read(), but a file of image positions (px, py) may leave out the
/// x, y columns (they are then missing): for a track that is to be calibrated
/// (tb_calib_apply()).
tb_status tb_traj_read_pixels(const char *path, tb_traj *out);
/// Writes metadata, header and rows to `f` (`%.9g`, empty fields for NaN).
tb_status tb_traj_write(FILE *f, const tb_traj *tr);
/// Writes to `path` through a temporary file that is renamed on success, so
/// an interrupted write never leaves a truncated file. "-" writes stdout.
tb_status tb_traj_save(const char *path, const tb_traj *tr);

#ifdef __cplusplus
}
#endif
#endif
