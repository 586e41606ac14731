// Circle fits: the algebraic Hyper fit as the seed and the geometric fit
// (orthogonal distances, GSL's trust-region Levenberg-Marquardt), with a
// centre that may move at constant velocity (a trochoid, for a drifting orbit).
//
// References: W. Gander, G. Golub, R. Strebel, "Least-squares fitting of
// circles and ellipses", BIT 34 (1994) 558-578 (the geometric fit and its
// test data); A. Al-Sharadqah, N. Chernov, "Error analysis for circle fitting
// algorithms", Electron. J. Statist. 3 (2009) 886-911 (the Hyper fit, and the
// geometric fit's essential bias sigma^2 / (2 R) in the radius).
#include "circlefit.h"

#include <float.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include <gsl/gsl_blas.h>
#include <gsl/gsl_eigen.h>
#include <gsl/gsl_errno.h>
#include <gsl/gsl_linalg.h>
#include <gsl/gsl_multilarge_nlinear.h>

#include "tailbeat/orbit.h"
#include "gsl_policy.h"

tb_status tb_circle_hyper(const double *x, const double *y, size_t n, double c[3])
{
    if (n < 3) return tb_fail(TB_ERR_INPUT, "circle fit: %zu points, need at least 3", n);
    double mx = 0, my = 0;
    for (size_t i = 0; i < n; i++) {
        if (!isfinite(x[i]) || !isfinite(y[i]))
            return tb_fail(TB_ERR_INPUT, "circle fit: point %zu is not finite", i);
        mx += x[i];
        my += y[i];
    }
    mx /= (double)n;
    my /= (double)n;
    double s2 = 0;
    for (size_t i = 0; i < n; i++) s2 += (x[i] - mx) * (x[i] - mx) + (y[i] - my) * (y[i] - my);
    double s = sqrt(s2 / (double)n);
    if (!(s > 1e-12 * (1 + fabs(mx) + fabs(my))))
        return tb_fail(TB_ERR_INPUT, "circle fit: all %zu points are at the same position (%g, %g)", n, mx, my);
    // Moments of Z = [z, u, v, 1] on centred data scaled to unit RMS radius,
    // so that M is well conditioned whatever the units and the offset.
    double M[16] = {0};
    for (size_t i = 0; i < n; i++) {
        double u = (x[i] - mx) / s, v = (y[i] - my) / s, row[4] = {u * u + v * v, u, v, 1};
        for (int a = 0; a < 4; a++)
            for (int b = a; b < 4; b++) M[a * 4 + b] += row[a] * row[b];
    }
    for (int a = 0; a < 4; a++)
        for (int b = a; b < 4; b++) { M[a * 4 + b] /= (double)n; M[b * 4 + a] = M[a * 4 + b]; }
    double zbar = M[3]; // mean of z (1 by the scaling)
    tb_status st = TB_OK;
    gsl_eigen_symmv_workspace *ws = gsl_eigen_symmv_alloc(4);
    gsl_matrix *E = gsl_matrix_alloc(4, 4), *V = gsl_matrix_alloc(4, 4), *K = gsl_matrix_alloc(4, 4);
    gsl_vector *ev = gsl_vector_alloc(4);
    if (!ws || !E || !V || !K || !ev) { st = tb_fail(TB_ERR_NOMEM, "circle fit: out of memory"); goto done; }
    double A[4];
    gsl_matrix_view Mv = gsl_matrix_view_array(M, 4, 4);
    gsl_matrix_memcpy(E, &Mv.matrix);
    gsl_eigen_symmv(E, ev, V, ws);
    gsl_eigen_symmv_sort(ev, V, GSL_EIGEN_SORT_VAL_ASC);
    double lmin = gsl_vector_get(ev, 0), lmax = gsl_vector_get(ev, 3);
    if (lmin < 1e-14 * lmax) {
        // The points lie exactly on a circle (or line): M's null vector is the fit.
        for (int a = 0; a < 4; a++) A[a] = gsl_matrix_get(V, a, 0);
    } else {
        // Generalised eigenproblem M A = eta N A with Hyper's constraint matrix N
        // (centred data: x-bar = y-bar = 0), solved as in Chernov's HyperSVD:
        // W = M^(1/2), eigenvectors of W N^-1 W, A = W^-1 A*, smallest positive eta.
        double W[16], Wi[16], Ni[16] = {0};
        for (int a = 0; a < 4; a++)
            for (int b = 0; b < 4; b++) {
                double w = 0, wi = 0;
                for (int k = 0; k < 4; k++) {
                    double vk = gsl_matrix_get(V, a, k) * gsl_matrix_get(V, b, k), l = gsl_vector_get(ev, k);
                    w += vk * sqrt(l);
                    wi += vk / sqrt(l);
                }
                W[a * 4 + b] = w;
                Wi[a * 4 + b] = wi;
            }
        // N = [[8 zbar, 0, 0, 2], [0, 1, 0, 0], [0, 0, 1, 0], [2, 0, 0, 0]].
        Ni[0 * 4 + 3] = Ni[3 * 4 + 0] = 0.5;
        Ni[1 * 4 + 1] = Ni[2 * 4 + 2] = 1;
        Ni[3 * 4 + 3] = -2 * zbar;
        for (int a = 0; a < 4; a++)
            for (int b = 0; b < 4; b++) {
                double k = 0;
                for (int p = 0; p < 4; p++)
                    for (int q = 0; q < 4; q++) k += W[a * 4 + p] * Ni[p * 4 + q] * W[q * 4 + b];
                gsl_matrix_set(K, a, b, k);
            }
        for (int a = 0; a < 4; a++)
            for (int b = 0; b < a; b++) {
                double m = 0.5 * (gsl_matrix_get(K, a, b) + gsl_matrix_get(K, b, a));
                gsl_matrix_set(K, a, b, m);
                gsl_matrix_set(K, b, a, m);
            }
        gsl_eigen_symmv(K, ev, V, ws);
        gsl_eigen_symmv_sort(ev, V, GSL_EIGEN_SORT_VAL_ASC);
        int pick = -1;
        for (int k = 0; k < 4 && pick < 0; k++)
            if (gsl_vector_get(ev, k) > 0) pick = k;
        if (pick < 0) { st = tb_fail(TB_ERR_SOLVER, "circle fit: Hyper fit found no positive eigenvalue"); goto done; }
        for (int a = 0; a < 4; a++) {
            A[a] = 0;
            for (int b = 0; b < 4; b++) A[a] += Wi[a * 4 + b] * gsl_matrix_get(V, b, pick);
        }
    }
    // A z + B u + C v + D = 0; a line when A vanishes.
    double disc = A[1] * A[1] + A[2] * A[2] - 4 * A[0] * A[3];
    if (!(disc > 0) || !(fabs(A[0]) > 1e-9 * sqrt(disc))) {
        st = tb_fail(TB_ERR_INPUT, "circle fit: the %zu points are collinear (no finite circle)", n);
        goto done;
    }
    c[0] = mx - s * A[1] / (2 * A[0]);
    c[1] = my - s * A[2] / (2 * A[0]);
    c[2] = s * sqrt(disc) / (2 * fabs(A[0]));
done:
    gsl_eigen_symmv_free(ws);
    gsl_matrix_free(E);
    gsl_matrix_free(V);
    gsl_matrix_free(K);
    gsl_vector_free(ev);
    return st;
}

// Inlined into the fit's passes over the points; tb_geom_resid is its
// external face.
static inline double geom_resid(const double *par, int np, double x, double y, double tau, double *J)
{
    double cx = par[TB_GP_CX], cy = par[TB_GP_CY];
    if (np == 5) { cx += par[TB_GP_VX] * tau; cy += par[TB_GP_VY] * tau; }
    double dx = x - cx, dy = y - cy, d = sqrt(dx * dx + dy * dy);
    if (J) {
        // A point at the centre has no orthogonal direction; it adds no gradient.
        double ux = d > 0 ? dx / d : 0, uy = d > 0 ? dy / d : 0;
        J[TB_GP_CX] = -ux;
        J[TB_GP_CY] = -uy;
        J[TB_GP_R] = -1;
        if (np == 5) { J[TB_GP_VX] = -ux * tau; J[TB_GP_VY] = -uy * tau; }
    }
    return d - par[TB_GP_R];
}

double tb_geom_resid(const double *par, int np, double x, double y, double tau, double *J)
{
    return geom_resid(par, np, x, y, tau, J);
}

// The fit runs on centred and scaled coordinates: (x - mx) / s, tau / ts,
// copied once into u, v, w.
typedef struct lm_data {
    const double *x, *y, *tau;
    size_t n;
    int np;
    double mx, my, s, ts;
    double *u, *v, *w;
} lm_data;

#define SHIFT 1.0
// Step and gradient tolerance in scaled units (radius 1): far below any
// standard error the data can support.
#define XTOL 1e-10

// Internal parameters to scaled circle parameters.
static void unshift(const gsl_vector *p, int np, double *par)
{
    for (int k = 0; k < np; k++) par[k] = gsl_vector_get(p, (size_t)k) - (k == TB_GP_R ? 0 : SHIFT);
}

static int lm_f(const gsl_vector *p, void *vd, gsl_vector *f)
{
    const lm_data *d = vd;
    double par[TB_GP_MAX];
    unshift(p, d->np, par);
    double *fd = f->data;
    const size_t fs = f->stride;
    for (size_t i = 0; i < d->n; i++) fd[i * fs] = geom_resid(par, d->np, d->u[i], d->v[i], d->w[i], NULL);
    return GSL_SUCCESS;
}

// Jacobian products for GSL's large-problem interface: v = J' u or J u, and
// J'J, accumulated in one pass without storing the n x np Jacobian (10^5
// samples: the stored Jacobian's memory traffic cost more than the fit).
static int lm_df(CBLAS_TRANSPOSE_t trans, const gsl_vector *p, const gsl_vector *u, void *vd, gsl_vector *v,
                 gsl_matrix *JTJ)
{
    const lm_data *d = vd;
    double par[TB_GP_MAX], J[TB_GP_MAX], jtj[TB_GP_MAX * TB_GP_MAX] = {0}, jtu[TB_GP_MAX] = {0};
    unshift(p, d->np, par);
    const int np = d->np;
    double up[TB_GP_MAX] = {0};
    if (u && v && trans != CblasTrans)
        for (int a = 0; a < np; a++) up[a] = gsl_vector_get(u, (size_t)a);
    for (size_t i = 0; i < d->n; i++) {
        geom_resid(par, np, d->u[i], d->v[i], d->w[i], J);
        if (u && v) {
            if (trans == CblasTrans) {
                double ui = u->data[i * u->stride];
                for (int a = 0; a < np; a++) jtu[a] += J[a] * ui;
            } else {
                double s = 0;
                for (int a = 0; a < np; a++) s += J[a] * up[a];
                v->data[i * v->stride] = s;
            }
        }
        if (JTJ)
            for (int a = 0; a < np; a++)
                for (int b = 0; b <= a; b++) jtj[a * np + b] += J[a] * J[b];
    }
    if (u && v && trans == CblasTrans)
        for (int a = 0; a < np; a++) gsl_vector_set(v, (size_t)a, jtu[a]);
    if (JTJ)
        for (int a = 0; a < np; a++)
            for (int b = 0; b <= a; b++) {
                gsl_matrix_set(JTJ, (size_t)a, (size_t)b, jtj[a * np + b]);
                gsl_matrix_set(JTJ, (size_t)b, (size_t)a, jtj[a * np + b]);
            }
    return GSL_SUCCESS;
}

// One Levenberg-Marquardt run on the prescaled points of d; q (internal
// parameters) holds the seed and receives the fit.
static int lm_run(lm_data *d, double *q, size_t *iters)
{
    const size_t n = d->n, np = (size_t)d->np;
    gsl_multilarge_nlinear_parameters fp = gsl_multilarge_nlinear_default_parameters();
    fp.trs = gsl_multilarge_nlinear_trs_lm;
    fp.solver = gsl_multilarge_nlinear_solver_cholesky; // normal equations: n >> np
    gsl_multilarge_nlinear_workspace *w = gsl_multilarge_nlinear_alloc(gsl_multilarge_nlinear_trust, &fp, n, np);
    if (!w) return GSL_ENOMEM;
    gsl_multilarge_nlinear_fdf fdf;
    memset(&fdf, 0, sizeof fdf);
    fdf.f = lm_f;
    fdf.df = lm_df;
    fdf.n = n;
    fdf.p = np;
    fdf.params = d;
    gsl_vector_view x0 = gsl_vector_view_array(q, np);
    int info = 0, gs = gsl_multilarge_nlinear_init(&x0.vector, &fdf, w);
    // A seed that already fits to rounding error (exact data) admits no
    // decreasing step, and LM would spin to its iteration limit.
    double f0 = gsl_blas_dnrm2(gsl_multilarge_nlinear_residual(w)) / sqrt((double)n);
    if (gs == GSL_SUCCESS && !(f0 < 1e-13)) gs = gsl_multilarge_nlinear_driver(200, XTOL, XTOL, 0, NULL, NULL, &info, w);
    if (gs == GSL_EMAXITER && gsl_blas_dnrm2(gsl_multilarge_nlinear_residual(w)) / sqrt((double)n) < 1e-12) gs = GSL_SUCCESS;
    // GSL_ENOPROG: no further decrease possible, i.e. converged to rounding.
    if (gs == GSL_ENOPROG) gs = GSL_SUCCESS;
    gsl_vector *sol = gsl_multilarge_nlinear_position(w);
    for (size_t k = 0; k < np; k++) q[k] = gsl_vector_get(sol, k);
    *iters += gsl_multilarge_nlinear_niter(w);
    gsl_multilarge_nlinear_free(w);
    return gs;
}

tb_status tb_geom_fit(const double *x, const double *y, const double *tau, size_t n, int np, double *par, int *iters)
{
    if (np != 3 && np != 5) return tb_fail(TB_ERR_USAGE, "geometric fit: np must be 3 or 5, got %d", np);
    if (n <= (size_t)np) return tb_fail(TB_ERR_INPUT, "geometric fit: %zu points for %d parameters", n, np);
    tb_gsl_errors_as_values();
    lm_data d = {x, y, np == 5 ? tau : NULL, n, np, 0, 0, 1, 1, NULL, NULL, NULL};
    for (size_t i = 0; i < n; i++) { d.mx += x[i]; d.my += y[i]; }
    d.mx /= (double)n;
    d.my /= (double)n;
    d.s = fabs(par[TB_GP_R]) > 0 && isfinite(par[TB_GP_R]) ? fabs(par[TB_GP_R]) : 1;
    if (np == 5) {
        double tmax = 0;
        for (size_t i = 0; i < n; i++) tmax = fmax(tmax, fabs(tau[i]));
        d.ts = tmax > 0 ? tmax : 1;
    }
    d.u = malloc(3 * n * sizeof(double));
    if (!d.u) return tb_fail(TB_ERR_NOMEM, "geometric fit: out of memory for %zu points", n);
    d.v = d.u + n;
    d.w = d.v + n;
    for (size_t i = 0; i < n; i++) {
        d.u[i] = (x[i] - d.mx) / d.s;
        d.v[i] = (y[i] - d.my) / d.s;
        d.w[i] = np == 5 ? tau[i] / d.ts : 0;
    }
    // Internal parameters are O(1) (offset by SHIFT), because GSL's step test
    // |dx| <= xtol (|x| + xtol) is relative: a centre at the centroid or a
    // drift of zero would otherwise never pass it.
    double q[TB_GP_MAX];
    q[TB_GP_CX] = (par[TB_GP_CX] - d.mx) / d.s + SHIFT;
    q[TB_GP_CY] = (par[TB_GP_CY] - d.my) / d.s + SHIFT;
    q[TB_GP_R] = par[TB_GP_R] / d.s;
    if (np == 5) { q[TB_GP_VX] = par[TB_GP_VX] * d.ts / d.s + SHIFT; q[TB_GP_VY] = par[TB_GP_VY] * d.ts / d.s + SHIFT; }
    size_t it = 0;
    int gs = GSL_SUCCESS;
    gs = lm_run(&d, q, &it);
    free(d.u);
    if (gs == GSL_ENOMEM) return tb_fail(TB_ERR_NOMEM, "geometric fit: out of memory for %zu points", n);
    if (gs != GSL_SUCCESS || !isfinite(q[TB_GP_R]))
        return tb_fail(TB_ERR_SOLVER, "geometric fit of %zu points did not converge: %s", n, gsl_strerror(gs));
    par[TB_GP_CX] = d.mx + d.s * (q[TB_GP_CX] - SHIFT);
    par[TB_GP_CY] = d.my + d.s * (q[TB_GP_CY] - SHIFT);
    par[TB_GP_R] = d.s * fabs(q[TB_GP_R]); // R and -R describe the same circle
    if (np == 5) { par[TB_GP_VX] = (q[TB_GP_VX] - SHIFT) * d.s / d.ts; par[TB_GP_VY] = (q[TB_GP_VY] - SHIFT) * d.s / d.ts; }
    if (iters) *iters = (int)it;
    return TB_OK;
}

tb_status tb_circle_fit_ex(const double *x, const double *y, size_t n, tb_circle *out)
{
    memset(out, 0, sizeof *out);
    tb_status st = tb_circle_hyper(x, y, n, out->seed);
    if (st) return st;
    double par[3] = {out->seed[0], out->seed[1], out->seed[2]};
    // Three points determine the circle: the algebraic fit is exact.
    if (n > 3 && (st = tb_geom_fit(x, y, NULL, n, 3, par, &out->iterations))) return st;
    out->cx_m = par[0];
    out->cy_m = par[1];
    out->r_m = par[2];
    double JtJ[9] = {0}, rss = 0, J[3];
    for (size_t i = 0; i < n; i++) {
        double r = tb_geom_resid(par, 3, x[i], y[i], 0, J);
        rss += r * r;
        for (int a = 0; a < 3; a++)
            for (int b = 0; b < 3; b++) JtJ[a * 3 + b] += J[a] * J[b];
    }
    out->se[0] = out->se[1] = out->se[2] = NAN;
    out->sigma_m = n > 3 ? sqrt(rss / (double)(n - 3)) : NAN;
    out->r_unbiased_m = n > 3 ? par[2] - out->sigma_m * out->sigma_m / (2 * par[2]) : par[2];
    if (n > 3) {
        gsl_matrix_view A = gsl_matrix_view_array(JtJ, 3, 3);
        if (gsl_linalg_cholesky_decomp1(&A.matrix) == GSL_SUCCESS && gsl_linalg_cholesky_invert(&A.matrix) == GSL_SUCCESS)
            for (int a = 0; a < 3; a++) out->se[a] = out->sigma_m * sqrt(gsl_matrix_get(&A.matrix, (size_t)a, (size_t)a));
    }
    return TB_OK;
}

tb_status tb_circle_fit(const double *x, const double *y, size_t n, double c[3], double se[3])
{
    tb_circle f;
    tb_status st = tb_circle_fit_ex(x, y, n, &f);
    if (st) return st;
    c[0] = f.cx_m;
    c[1] = f.cy_m;
    c[2] = f.r_m;
    if (se) memcpy(se, f.se, sizeof f.se);
    return TB_OK;
}
