// Shared between discover.c and residuals.c (private to analysis/).
#ifndef TB_DISCOVER_INT_H
#define TB_DISCOVER_INT_H

#include "tailbeat/discover.h"
#include "trajfit.h"

// Fills d->trials[] (base and best-model residual figures of every trial)
// and d->signature. `base` and `best` are the fitted parameter sets.
// Writes plots into plot_dir when it is not empty.
int dz_residual_analysis(dz_campaign *c, const tb_manifest *man, const dz_params *base, const dz_params *best,
                         tb_discovery *d, const char *plot_dir);

#endif
