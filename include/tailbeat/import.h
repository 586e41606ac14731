/// \file import.h
/// Import of real trajectories into tailbeat's formats (interface of
/// `tailbeat import`). Source: the Tan lab robotic-fish data of
/// shared/real/tanlab-koopman (folders Amp<A>Bias<B>/STATES<k>.txt, columns
/// t, surge, sway, yaw rate, heading, x, y; tail beat at 1 Hz).
#ifndef TAILBEAT_IMPORT_H
#define TAILBEAT_IMPORT_H

#include <stdbool.h>
#include <stddef.h>

#include "tailbeat/status.h"

#ifdef __cplusplus
extern "C" {
#endif

/// Options; start from tb_import_opts_default().
typedef struct tb_import_opts {
    int namp;                ///< amplitudes (deg) to import; 0: all
    double amp_deg[16];
    int nbias;               ///< biases (deg) to import; 0: all
    double bias_deg[32];
} tb_import_opts;

tb_import_opts tb_import_opts_default(void);

/// What an import found: enough to say what can be identified.
typedef struct tb_import_stats {
    int folders;             ///< pattern folders read
    int trials;              ///< trajectories written
    int skipped;             ///< files that could not be used (named on stderr)
    double min_duration_s, max_duration_s, mean_duration_s;
    int turning;             ///< trials with a nonzero bias
    int full_revolution;     ///< turning trials whose heading turns by 2 pi or more
    double max_revolutions;  ///< largest heading change, in turns
    double mean_speed_mps;   ///< mean speed over all trials
} tb_import_stats;

/// Converts DIR (the trainingData folder, or the folder holding it) into one
/// Trajectory CSV per trial (t, x, y, psi, u, v, r with the pattern in the
/// metadata, `# synthetic: false`) in OUTDIR/traj/ where OUTDIR is the
/// manifest's folder, and writes the Trial manifest. Refuses to write inside
/// DIR. Every file is written atomically.
tb_status tb_import_tanlab(const char *dir, const char *manifest, const tb_import_opts *o, tb_import_stats *stats);

/// Writes, in words, what the imported trials can and cannot identify.
void tb_import_explain(const tb_import_stats *s, char *out, size_t cap);

#ifdef __cplusplus
}
#endif
#endif
