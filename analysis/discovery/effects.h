// The listed candidate effects of discovery (private to analysis/): each
// effect's parameters as free parameters of the trajectory fit (name as in
// docs/formats.md, place inside dz_params, typical size, lower bound), their
// start values, a phrase for the summary in words, and what a campaign's
// design must contain to reveal the effect. The public names and the
// parameter mapping (tb_effect_name, tb_effect_set, ...) are defined here too.
#ifndef TB_EFFECTS_H
#define TB_EFFECTS_H

#include <stdbool.h>
#include <stddef.h>

#include "tailbeat/discover.h"
#include "trajfit.h"

// Free parameter i (0..TB_BASE_NPARAMS-1) of the base model: cd, kd, cl_beta,
// tail_depth.
const dz_pdesc *dz_base_pdesc(int i);
// Free parameter i of effect e (0 <= i < tb_effect_nparams(e)).
const dz_pdesc *dz_effect_pdesc(tb_effect_id e, int i);

// Appends the first `nbase` base parameters to d[*np...] (DZ_MAXP entries).
void dz_desc_add_base(int nbase, dz_pdesc *d, int *np);
// Appends effect e's parameters to d[*np...].
void dz_desc_add_effect(tb_effect_id e, dz_pdesc *d, int *np);
// Sets effect e's parameters in *p to their start values (the effect off, or
// a typical size where "off" is a boundary).
void dz_effect_start(tb_effect_id e, dz_params *p);
// Parameter i of effect e switched off (as in tb_effects_none()).
double dz_effect_off_value(tb_effect_id e, int i);
// Switches effect e off in *p (its parameters as in tb_effects_none()).
void dz_effect_off(tb_effect_id e, dz_params *p);
// Whether effect e's last parameter may be held at its "off" value while the
// others are fitted, when the campaign cannot determine it: it is a
// correction of the first (aoa_drag's kd1, tail_flex's lag), so the effect
// keeps its meaning without it. A current needs both of its components.
bool dz_effect_can_hold_last(tb_effect_id e);
// Sets effect e's last parameter in *p to its "off" value.
void dz_effect_hold_last(tb_effect_id e, dz_params *p);
// Whether a fitted parameter (value +- se, variance inflation vif, "off" at
// off_value) is confounded with the other fitted parameters: variance
// inflation above vif_max, unless the fit still puts it more than 5 SE from
// "off" (the data then determine it, in combination with the others, and
// its SE says how well: a servo lag of 0.09 +- 0.012 s with a variance
// inflation of 1100 is determined); always above 100 vif_max, where the
// linearised SE itself is not to be trusted. The leading step's candidates
// and every later step are judged by this one rule.
bool dz_param_confounded(double value, double se, double vif, double off_value, double vif_max);
// Whether library term t is the same force as listed effect e (linear_drag:
// surge:u, the coefficient -b). Such a term is left out of the screening
// while e is a candidate: the listed effect stands for it, with its name.
bool dz_effect_is_term(tb_effect_id e, const tb_term *t);
// Reads the base coefficients of p in the order of dz_base_pdesc.
void dz_base_values(const dz_params *p, double v[TB_BASE_NPARAMS]);

// What an effect's physical range depends on in a campaign: the robot's
// typical speed over ground and the largest |bias| of the trials.
typedef struct dz_phys_context {
    double speed_mps, bias_max_rad;
} dz_phys_context;
// Whether effect e's parameters in *p lie inside the range a real robot's
// effect can have (docs/formats.md), not on its edge; else false, with the
// reason in why. An effect outside it is not named.
bool dz_effect_physical(tb_effect_id e, const dz_params *p, const dz_phys_context *ctx, char *why, size_t cap);
// The physical range of effect e's parameter i (false: none stated as numbers).
bool dz_effect_range(tb_effect_id e, int i, double *lo, double *hi);

// "a uniform water current", ... (for the summary paragraph).
const char *dz_effect_phrase(tb_effect_id e);

// Design-level identifiability: false (with the reason in why) when the
// trials idx cannot reveal effect e whatever the data quality.
bool dz_effect_identifiable(const dz_campaign *c, const int *idx, int nidx, tb_effect_id e, char *why, size_t cap);

#endif
