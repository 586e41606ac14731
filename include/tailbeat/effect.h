/// \file effect.h
/// The listed candidate effects of model discovery (docs/formats.md): their
/// names, parameters, and how they set a model's tb_effects.
#ifndef TAILBEAT_EFFECT_H
#define TAILBEAT_EFFECT_H

#include "tailbeat/model.h"
#include "tailbeat/status.h"

#ifdef __cplusplus
extern "C" {
#endif

/// Candidate effects, named as in docs/formats.md.
typedef enum tb_effect_id {
    TB_EFFECT_NONE, TB_EFFECT_CURRENT, TB_EFFECT_SERVO_LAG, TB_EFFECT_BIAS_OFFSET, TB_EFFECT_AOA_DRAG,
    TB_EFFECT_LINEAR_DRAG, TB_EFFECT_TAIL_FLEX, TB_EFFECT_TIMEBASE,
    TB_EFFECT_COUNT
} tb_effect_id;

#define TB_EFFECT_MAX_PARAMS 2 ///< parameters of an effect at most

/// "none", "current", "servo_lag", ... (never NULL).
const char *tb_effect_name(tb_effect_id e);
/// Parses a name; TB_ERR_INPUT (message lists the names) when unknown.
tb_status tb_effect_parse(const char *name, tb_effect_id *out);
/// Number of parameters (0 for none).
int tb_effect_nparams(tb_effect_id e);
/// Parameter name as in formats.md ("vx", "tau", "delta", "cd1", ...).
const char *tb_effect_param_name(tb_effect_id e, int i);
/// Sets the effect's fields of `fx` from its parameters in formats.md units
/// (delta and lag in rad, scale true/recorded time).
void tb_effect_set(tb_effect_id e, const double *params, tb_effects *fx);
/// Parameter i of effect e (value and SE in formats.md units) for a reader,
/// in a convenient unit with the SE's precision (fmt.h): "2.66 ± 0.02 mm/s"
/// (currents in mm/s, the servo lag in ms, angles in deg). se may be NaN.
const char *tb_effect_param_text(tb_effect_id e, int i, double value, double se, char *buf, size_t cap);
/// The effect in words with its parameters (se may be NULL): "a uniform
/// water current, vx = 2.66 ± 0.02 mm/s, vy = ... (pool frame)".
const char *tb_effect_words(tb_effect_id e, const double *params, const double *se, char *buf, size_t cap);
/// Reads the effect's parameters back from `fx`.
void tb_effect_get(tb_effect_id e, const tb_effects *fx, double *params);

#ifdef __cplusplus
}
#endif
#endif
