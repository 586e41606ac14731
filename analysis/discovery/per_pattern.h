// The base coefficients fitted pattern by pattern (private to analysis/):
// the paper's Table 2 (C_D, K_D per bias, from which (29)-(30) follow) for
// any campaign and every coefficient discovery fits.
#ifndef TB_PER_PATTERN_H
#define TB_PER_PATTERN_H

#include "progress.h"
#include "tailbeat/discover.h"
#include "trajfit.h"

// Fits the base coefficients marked in fit[] (dz_base_pdesc order: C_D, K_D,
// C_Lbeta, the tail depth) of the model p on each
// pattern's trials alone (every trial of the same bias, amplitude and
// frequency, held-out ones too), p's effects and terms held and its laws
// folded into that pattern's coefficients, each trial's nuisances refitted
// from p's (copies: p's own are not moved). A coefficient that the
// pattern's trials do not determine (relative SE above 50 %, or confounded
// by dz_param_confounded) is held at the campaign's value and the others
// refitted. Fills *out (out->p allocated); none marked leaves it not done.
tb_status dz_per_pattern(dz_campaign *c, const bool *fit, const dz_params *p, const tb_discover_opts *o, dz_progress *pg,
                         tb_per_pattern *out);

#endif
