/// \file fmt.h
/// Numbers formatted for a reader (the HTML report, the sentences of
/// discovery): a unit, and no more digits than the standard error supports.
/// Machine-readable outputs (JSON, CSV) keep full precision and do not use
/// these. Non-finite values are written as an en dash ("–"), never "nan".
/// Every function writes a NUL-terminated UTF-8 string into buf (truncated to
/// cap) and returns buf, so that calls can be nested in printf arguments.
#ifndef TAILBEAT_FMT_H
#define TAILBEAT_FMT_H

#include <stddef.h>

#ifdef __cplusplus
extern "C" {
#endif

/// "value ± se unit" with the standard error rounded to 2 significant digits
/// and the value to the same decimal place; to 1 significant digit when 2
/// would give the value more than 4. The SE and the value always end at the
/// same decimal place, so a value known to better than 1 part in 10^4 has
/// more than 4 digits ("273.783 ± 0.004 mm"). Powers of ten (|value| < 0.01 or >= 1e5) are written as
/// "(9.66 ± 0.12) × 10⁻⁴ unit". Without a usable SE (NaN, <= 0) the value alone
/// with 3 significant digits. unit may be NULL or "" (no unit).
const char *tb_fmt_value_se(char *buf, size_t cap, double value, double se, const char *unit);

/// value with `sig` significant digits (1..4; other values mean 3) and a unit.
const char *tb_fmt_value(char *buf, size_t cap, double value, int sig, const char *unit);

/// A length given in metres: in mm below 1 m ("61.3 mm", "273.8 ± 0.4 mm"),
/// in m from 1 m on. se_m may be NaN (no SE: 3 significant digits).
const char *tb_fmt_length(char *buf, size_t cap, double value_m, double se_m);

/// A percentage change with its sign: "-61 %", "+4.2 %", "-0.3 %" (integers
/// from 10 % on, one decimal below).
const char *tb_fmt_pct(char *buf, size_t cap, double pct);

#ifdef __cplusplus
}
#endif
#endif
