/// \file terms.h
/// The open library of terms (docs/formats.md "Extension of the model"):
/// products of u, v, r, alpha, alphadot, amp, abs(u), abs(v), abs(r) added,
/// with a coefficient, to the right-hand side of a body equation (5)-(7). The
/// text form is `EQ:TERM[=COEF]`, e.g. `sway:v*abs(v)=-0.8`, with the factors
/// in the order u, v, r, alpha, alphadot, amp, abs(u), abs(v), abs(r) joined
/// by `*`, and `1` for a constant. amp (the trial's commanded tail-beat
/// amplitude, rad) is an extension of docs/formats.md's grammar: the default
/// library does not use it, a `--terms` list may.
#ifndef TAILBEAT_TERMS_H
#define TAILBEAT_TERMS_H

#include <stdbool.h>
#include <stddef.h>

#include "tailbeat/model.h"
#include "tailbeat/status.h"

#ifdef __cplusplus
extern "C" {
#endif

#define TB_TERM_MAX_DEGREE 4  ///< factors in one term at most
#define TB_TERM_LIBRARY_SIZE 72 ///< 3 equations x (21 monomials of degree <= 2 + u|u|, v|v|, r|r|)
#define TB_TERM_TEXT_MAX 96   ///< enough for any formatted term with its equation and coefficient

/// "surge", "sway", "yaw".
const char *tb_equation_name(tb_equation eq);
/// Parses "surge", "sway" or "yaw"; TB_ERR_INPUT naming the text otherwise.
tb_status tb_equation_parse(const char *s, tb_equation *out);

/// Parses the product TERM ("v*abs(v)", "1") for equation `eq`, coef 0.
/// Factors may come in any order; a bad factor is a TB_ERR_INPUT whose
/// message names it ("term 'v*abz(v)': unknown factor 'abz(v)'").
tb_status tb_term_parse_expr(tb_equation eq, const char *s, tb_term *out);
/// Parses "EQ:TERM" or "EQ:TERM=COEF" (coef 0 when absent; COEF finite, in
/// N or N m per unit of the term).
tb_status tb_term_parse(const char *s, tb_term *out);
/// Writes the canonical product ("v*abs(v)", "1") into buf; returns buf.
char *tb_term_format_expr(const tb_term *t, char *buf, size_t cap);
/// Writes "EQ:TERM" into buf; returns buf.
char *tb_term_format(const tb_term *t, char *buf, size_t cap);
/// Same equation and product (coefficients not compared).
bool tb_term_same(const tb_term *a, const tb_term *b);
/// Number of factors (0 for the constant).
int tb_term_degree(const tb_term *t);

/// The full open library, in a fixed order (surge, sway, yaw; within each,
/// the constant, degree 1, degree 2, then u|u|, v|v|, r|r|), coefficients 0.
/// Writes min(cap, TB_TERM_LIBRARY_SIZE) terms; returns TB_TERM_LIBRARY_SIZE.
int tb_term_library(tb_term *lib, int cap);

/// Parses a comma-separated list of "EQ:TERM" items into lib[0..*n) (at most
/// cap). A bad item is a TB_ERR_INPUT naming the item and the bad factor.
tb_status tb_term_parse_list(const char *s, tb_term *lib, int cap, int *n);

/// A library from a specification: "EQ:TERM,EQ:TERM,..." (exactly those) or
/// "+EQ:TERM,..." (the full library and those, duplicates once). At most cap.
tb_status tb_term_library_spec(const char *spec, tb_term *lib, int cap, int *n);

/// Adds the term (with its coefficient) to the model's effects; an existing
/// term of the same equation and product has the coefficient added instead.
/// TB_ERR_INPUT when TB_MAX_TERMS are in use already.
tb_status tb_effects_add_term(tb_effects *fx, const tb_term *t);

/// The SI unit of a term's coefficient: N (N m for yaw) per unit of the
/// product, u and v in m/s, r and alphadot in rad/s, alpha and amp in rad;
/// e.g. "N s²/m²" for sway:v*abs(v). Into buf; returns buf.
char *tb_term_coef_unit(const tb_term *t, char *buf, size_t cap);
/// Body equation eq with the terms of terms[0..n) that belong to it added
/// to the paper's right-hand side, with their SEs (se may be NULL):
/// "m1 du/dt = (5) - (4.2 ± 0.3) × 10⁻³ N s/rad · v*alphadot". Into buf.
char *tb_term_equation(tb_equation eq, const tb_term *terms, const double *se, int n, char *buf, size_t cap);

/// The term in words, e.g. "u|u|", "u alpha", "a constant" (into buf).
char *tb_term_words(const tb_term *t, char *buf, size_t cap);

/// One sentence saying what a term of coefficient `coef` in model `m` is
/// physically, judged at the states x[6 k .. 6 k + 5] = (u, v, r, alpha,
/// alphadot, amp) (TB_TERM_NVAR per state), k < nstates, of a campaign: its RMS force there against the base
/// model's corresponding force (body drag for surge, lift and sway drag for
/// sway, drag moment for yaw), whether it adds to that force or opposes it,
/// and the physical reading of its form. For example "a surge force
/// proportional to u|u|, 30 % of the body drag and adding to it: ...".
char *tb_term_meaning(const tb_term *t, double coef, const tb_model *m, int nstates, const double *x, char *buf,
                      size_t cap);

#ifdef __cplusplus
}
#endif
#endif
