// Identification of a robot of unknown mass (private to analysis/): the base
// model's physically meaningful parameters within physical bounds, an
// identifiability analysis from the Fisher information of the fit, and the
// undetermined parameters held at the full fit's values, said so.
#ifndef TB_IDENTIFIABILITY_H
#define TB_IDENTIFIABILITY_H

#include "json.h"
#include "tailbeat/discover.h"
#include "trajfit.h"

#define DZ_UNKNOWN_NP 7 // C_D, K_D, C_Lbeta, tail depth, m2/m1, J3/m1, tail length

// Parameter descriptors (with their physical bounds) of the unknown-robot fit.
extern const dz_pdesc DZ_UNKNOWN_PD[DZ_UNKNOWN_NP];

// The paper's values of those parameters for robot rb (into *p's fields).
void dz_paper_params(const tb_robot *rb, dz_params *p);

typedef struct dz_ident_opts {
    double rel_se_max;   // a parameter is determined when its relative SE is below this (default 0.5)
} dz_ident_opts;

dz_ident_opts dz_ident_opts_default(void);

// Analysis of a fit of the parameters d[0..np-1] (fr from dz_fit): singular
// values of the Fisher information F = D J^T J D / s^2 in relative units
// (D = diag(value / scale)), relative SEs, and the determined set: the
// parameter with the largest relative SE above rel_se_max is fixed (its row
// and column leave F) until every remaining one is below it. Fills id
// (treatment "fitted" for the determined, "fixed" for the others).
void dz_identify(const dz_fit_result *fr, const dz_pdesc *d, int np, const dz_params *paper, const dz_ident_opts *o,
                 tb_identifiability *id);

// The whole unknown-robot identification on the trials idx: fits every
// DZ_UNKNOWN_PD parameter from the paper's values (in stages), analyses it,
// holds the undetermined ones at the full fit's values and refits the rest. On return *p
// holds the result, dfree[0..*nfree-1] the fitted parameters' descriptors
// (for the candidate fits) and *fr the final fit.
int dz_fit_unknown_robot(dz_campaign *c, const int *idx, int nidx, dz_params *p, int max_iter, dz_pdesc *dfree,
                         int *nfree, tb_identifiability *id, dz_fit_result *fr);

// Parameters fitted (determined) in id.
int dz_ident_nfitted(const tb_identifiability *id);

// The discover JSON `identifiability` object.
void dz_identifiability_json(tb_json *j, const tb_identifiability *id);

#endif
