// The block-arrow solver of the discovery fits (analysis/discovery/lsq_block.c): on
// linear least-squares problems shaped like the fits' Jacobian (global
// columns, then per-trial blocks), GSL's trust-region driver with it reaches
// the solution that QR (gsl_multifit_linear) gives independently, and its
// covariance matches gsl_multifit_nlinear_covar, rank deficiency included.
#include <gsl/gsl_blas.h>
#include <gsl/gsl_multifit.h>
#include <gsl/gsl_multifit_nlinear.h>

#include "lsq_block.h"
#include "rng.h"

enum { LB_NP = 3, LB_NBLK = 6, LB_ROWS = 30 };

typedef struct lb_problem {
    dz_lsq_layout lay; // first: the solver reads it through the fdf's params
    int start[LB_NBLK + 1];
    gsl_matrix *J;
    gsl_vector *y;
} lb_problem;

// f(x) = J x - y.
static int lb_f(const gsl_vector *x, void *arg, gsl_vector *f)
{
    const lb_problem *pr = arg;
    gsl_blas_dgemv(CblasNoTrans, 1.0, pr->J, x, 0.0, f);
    gsl_vector_sub(f, pr->y);
    return GSL_SUCCESS;
}

static int lb_df(const gsl_vector *x, void *arg, gsl_matrix *J)
{
    (void)x;
    gsl_matrix_memcpy(J, ((const lb_problem *)arg)->J);
    return GSL_SUCCESS;
}

// Globals dense; block b (4 columns, the last one 2) non-zero in its own
// trial's rows only. `couple`: one row also touches the next block (the
// arrow then does not hold and the solver must go dense).
static void lb_make(lb_problem *pr, bool couple, unsigned long long seed)
{
    int p = LB_NP;
    pr->start[0] = LB_NP;
    for (int b = 0; b < LB_NBLK; b++) pr->start[b + 1] = (p += b + 1 < LB_NBLK ? 4 : 2);
    pr->lay = (dz_lsq_layout){.np = LB_NP, .nblocks = LB_NBLK, .start = pr->start};
    const size_t n = (size_t)LB_NBLK * LB_ROWS;
    pr->J = gsl_matrix_calloc(n, (size_t)p);
    pr->y = gsl_vector_alloc(n);
    for (int b = 0; b < LB_NBLK; b++)
        for (int r = 0; r < LB_ROWS; r++) {
            size_t row = (size_t)(b * LB_ROWS + r);
            for (int j = 0; j < LB_NP; j++) gsl_matrix_set(pr->J, row, (size_t)j, tb_rng_normal(&seed));
            for (int j = pr->start[b]; j < pr->start[b + 1]; j++) gsl_matrix_set(pr->J, row, (size_t)j, tb_rng_normal(&seed));
            gsl_vector_set(pr->y, row, tb_rng_normal(&seed));
        }
    if (couple) gsl_matrix_set(pr->J, 0, (size_t)pr->start[1], 0.7);
}

static void lb_free(lb_problem *pr)
{
    gsl_matrix_free(pr->J);
    gsl_vector_free(pr->y);
}

// The driver with the block solver against the QR solution of J x = y.
static int lb_check_solution(lb_problem *pr)
{
    const size_t n = pr->J->size1, p = pr->J->size2;
    gsl_multifit_nlinear_fdf fdf = {.f = lb_f, .df = lb_df, .n = n, .p = p, .params = pr};
    gsl_multifit_nlinear_parameters prm = gsl_multifit_nlinear_default_parameters();
    prm.solver = dz_lsq_block_solver;
    gsl_multifit_nlinear_workspace *w = gsl_multifit_nlinear_alloc(gsl_multifit_nlinear_trust, &prm, n, p);
    gsl_vector *x0 = gsl_vector_calloc(p), *c = gsl_vector_alloc(p);
    gsl_matrix *cov = gsl_matrix_alloc(p, p);
    gsl_multifit_linear_workspace *lw = gsl_multifit_linear_alloc(n, p);
    double chisq;
    int info, bad = 0;
    gsl_multifit_nlinear_init(x0, &fdf, w);
    gsl_multifit_nlinear_driver(100, 1e-12, 1e-12, 1e-12, NULL, NULL, &info, w);
    gsl_multifit_linear(pr->J, pr->y, c, cov, &chisq, lw);
    const gsl_vector *x = gsl_multifit_nlinear_position(w);
    for (size_t j = 0; j < p; j++)
        if (!(fabs(gsl_vector_get(x, j) - gsl_vector_get(c, j)) < 1e-8)) {
            fprintf(stderr, "  column %zu: block solver %.12g, QR %.12g\n", j, gsl_vector_get(x, j), gsl_vector_get(c, j));
            bad = 1;
        }
    gsl_multifit_linear_free(lw);
    gsl_matrix_free(cov);
    gsl_vector_free(c);
    gsl_vector_free(x0);
    gsl_multifit_nlinear_free(w);
    return bad;
}

static int test_lsq_block_solution_matches_qr(void)
{
    lb_problem pr;
    lb_make(&pr, false, 11);
    int bad = lb_check_solution(&pr);
    lb_free(&pr);
    CHECK(!bad);
    lb_make(&pr, true, 12); // not an arrow: solved densely, same answer
    bad = lb_check_solution(&pr);
    lb_free(&pr);
    CHECK(!bad);
    return 0;
}

// Covariance and J^T J against GSL's (QR with column pivoting), with a
// column repeated (rank deficient: that direction is zeroed by both).
static int test_lsq_block_covariance_matches_gsl(void)
{
    for (int dup = 0; dup < 2; dup++) {
        lb_problem pr;
        lb_make(&pr, false, 21 + (unsigned long long)dup);
        const size_t p = pr.J->size2;
        if (dup) { // the last block's second column repeats its first
            gsl_vector_view a = gsl_matrix_column(pr.J, p - 2), b = gsl_matrix_column(pr.J, p - 1);
            gsl_vector_memcpy(&b.vector, &a.vector);
        }
        gsl_matrix *c1 = gsl_matrix_alloc(p, p), *c2 = gsl_matrix_alloc(p, p), *jtj = gsl_matrix_alloc(p, p);
        int st = dz_lsq_covar(pr.J, &pr.lay, 1e-12, jtj, c1);
        gsl_multifit_nlinear_covar(pr.J, 1e-12, c2);
        // Two equal columns tie: either may be the one zeroed, by either
        // solver (rounding decides), so compare with the pair swapped where
        // the two zeroed different ones.
        const bool zero1a = gsl_matrix_get(c1, p - 2, p - 2) == 0, zero1b = gsl_matrix_get(c1, p - 1, p - 1) == 0;
        const bool zero2a = gsl_matrix_get(c2, p - 2, p - 2) == 0, zero2b = gsl_matrix_get(c2, p - 1, p - 1) == 0;
        const bool swap = dup && ((zero1a && zero2b && !zero2a) || (zero1b && zero2a && !zero2b));
        double worst = 0, scale = 0, worst_jtj = 0;
        for (size_t i = 0; i < p; i++)
            for (size_t j = 0; j < p; j++) {
                size_t si = swap && i >= p - 2 ? 2 * p - 3 - i : i, sj = swap && j >= p - 2 ? 2 * p - 3 - j : j;
                worst = fmax(worst, fabs(gsl_matrix_get(c1, si, sj) - gsl_matrix_get(c2, i, j)));
                scale = fmax(scale, fabs(gsl_matrix_get(c2, i, j)));
                double s = 0;
                for (size_t k = 0; k < pr.J->size1; k++) s += gsl_matrix_get(pr.J, k, i) * gsl_matrix_get(pr.J, k, j);
                worst_jtj = fmax(worst_jtj, fabs(s - gsl_matrix_get(jtj, i, j)));
            }
        gsl_matrix_free(c1);
        gsl_matrix_free(c2);
        gsl_matrix_free(jtj);
        lb_free(&pr);
        CHECK(st == GSL_SUCCESS);
        if (worst > 1e-9 * scale) fprintf(stderr, "  dup %d: covariance differs by %.3g (scale %.3g), swap %d\n", dup, worst, scale, swap);
        CHECK(worst <= 1e-9 * scale);
        if (dup) CHECK((zero1a || zero1b) && (zero2a || zero2b));
        CHECK(worst_jtj <= 1e-9);
    }
    return 0;
}
