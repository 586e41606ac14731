// The plan's JSON section (discover --design, tailbeat design --json) and
// the noncentral chi-square behind its powers (private to analysis/).
#ifndef TB_DESIGN_INT_H
#define TB_DESIGN_INT_H

#include "json.h"
#include "tailbeat/design.h"

// Writes the plan as an object under `key` (NULL inside an array or at the top).
void dz_design_json(tb_json *j, const char *key, const tb_plan *p);
// P(X > c), X noncentral chi-square with k degrees of freedom and
// noncentrality lambda (a Poisson mixture of central chi-squares).
double dz_ncchisq_Q(double c, int k, double lambda);

#endif
