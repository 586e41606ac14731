// Coefficient laws (private to analysis/): a base coefficient of the model
// (C_D, K_D, C_Lbeta, the tail's depth) made a law in a pattern factor,
// coefficient = c0 + c1 g, with g one of |bias|, bias^2, amp, amp^2 (rad)
// or freq (Hz), a constant of each trial (docs/formats.md, steps of kind
// law). The paper's own law in the bias, (29)-(30), is the listed effect
// aoa_drag; its two halves are not offered again as laws.
#ifndef TB_LAWS_H
#define TB_LAWS_H

#include <stdbool.h>
#include <stddef.h>

#include "tailbeat/model.h"
#include "trajfit.h"

enum { DZ_LAW_ABS_BIAS = TB_LAW_ABS_BIAS, DZ_LAW_BIAS2 = TB_LAW_BIAS2, DZ_LAW_AMP = TB_LAW_AMP, DZ_LAW_AMP2 = TB_LAW_AMP2,
       DZ_LAW_FREQ = TB_LAW_FREQ };

// "cd", "kd", "cl_beta", "tail_depth" (coef 0..3, the order of dz_base_pdesc).
const char *dz_law_coef_name(int coef);
// "abs(bias)", "bias^2", "amp", "amp^2", "freq".
const char *dz_law_factor_name(int factor);
// The factor's value for a pattern (rad, rad^2 or Hz).
double dz_law_g(int factor, const tb_pattern *pat);
// Parses "COEF:FACTOR" or "COEF~FACTOR", the step's name (cd:amp, kd~bias^2, ...); TB_ERR_INPUT with the
// names listed when unknown.
tb_status dz_law_parse(const char *s, int *coef, int *factor);
// Whether the law is half of aoa_drag (C_D in bias^2, K_D in |bias|: (29)-(30)), which is not offered again.
bool dz_law_is_aoa(int coef, int factor);
// The factor's degree in the pattern quantity: 2 for bias^2 and amp^2, else 1.
int dz_law_degree(int factor);
// Whether p holds any law.
bool dz_law_any(const dz_params *p);
// Adds p's laws at pattern pat to the coefficients (cd, kd, cl, tail_d).
void dz_law_apply(const dz_params *p, const tb_pattern *pat, double *cd, double *kd, double *cl, double *tail_d);
// A law's step name: "cd~amp".
void dz_law_name(int coef, int factor, char *buf, size_t cap);
// The law's sentence of meaning, from its c0 (the fitted base coefficient),
// its slope c1 and the range [gmin, gmax] of its factor over the trials:
// "the drag coefficient C_D grows with the tail-beat amplitude, by 40 %
// from 15 to 30 deg".
void dz_law_meaning(int coef, int factor, double c0, double c1, double gmin, double gmax, char *buf, size_t cap);
// The factor in a reader's unit (deg for bias and amplitude, Hz): the value
// of the pattern quantity behind g.
double dz_law_reader_value(int factor, double g, const char **unit);

#endif
