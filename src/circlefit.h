// Circle and drifting-circle (trochoid) fits, private to the library: the
// algebraic seed and the geometric Levenberg-Marquardt fit behind
// tb_circle_fit() and tb_orbit_fit().
#ifndef TB_CIRCLEFIT_H
#define TB_CIRCLEFIT_H

#include <stddef.h>

#include "tailbeat/status.h"

// Parameter layout of a geometric fit: np = 3 (fixed centre) or 5 (centre
// moving at constant velocity, c(t) = (cx, cy) + (vx, vy) tau).
enum { TB_GP_CX, TB_GP_CY, TB_GP_R, TB_GP_VX, TB_GP_VY, TB_GP_MAX };

// Geometric fit minimising the orthogonal distances to the (moving) circle.
// `tau` (times relative to the centre's reference time) is needed when np = 5.
// `par` holds the seed on entry and the fit on return; *iters may be NULL.
tb_status tb_geom_fit(const double *x, const double *y, const double *tau, size_t n, int np,
                      double *par, int *iters);

// Orthogonal residual of one point and, when J is not NULL, its gradient with
// respect to the np parameters.
double tb_geom_resid(const double *par, int np, double x, double y, double tau, double *J);

#endif
