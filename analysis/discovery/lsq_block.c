// Block-arrow normal-equations solver for GSL's trust-region least squares
// (see lsq_block.h).
//
// GSL calls a linear solver in three stages (gsl_multifit_nlinear.h): init
// once per Jacobian, presolve once per Levenberg-Marquardt parameter mu, and
// solve per right-hand side. Here init forms J^T J from the non-zeros of J,
// presolve factors J^T J + mu D^T D (by blocks when the layout holds, else
// densely) and solve returns dx = -(J^T J + mu D^T D)^-1 J^T f, the step that
// GSL's QR solver computes from the whole Jacobian.
#include "lsq_block.h"

#include <gsl/gsl_errno.h>
#include <gsl/gsl_linalg.h>
#include <gsl/gsl_permutation.h>
#include <math.h>
#include <stdbool.h>
#include <stdlib.h>
#include <string.h>

// --- small dense kernels (row-major, leading dimension ld) ---------------------

// In-place Cholesky A = L L^T of the n x n block at A (lower triangle; the
// upper one is left as it was). Non-zero when A is not positive definite.
static int chol(double *A, int n, int ld)
{
    for (int j = 0; j < n; j++) {
        double d = A[j * ld + j];
        for (int k = 0; k < j; k++) d -= A[j * ld + k] * A[j * ld + k];
        if (!(d > 0) || !isfinite(d)) return 1;
        d = sqrt(d);
        A[j * ld + j] = d;
        for (int i = j + 1; i < n; i++) {
            double s = A[i * ld + j];
            for (int k = 0; k < j; k++) s -= A[i * ld + k] * A[j * ld + k];
            A[i * ld + j] = s / d;
        }
    }
    return 0;
}

// x := (L L^T)^-1 x for the Cholesky factor L of chol().
static void chol_solve(const double *L, int n, int ld, double *x)
{
    for (int i = 0; i < n; i++) {
        double s = x[i];
        for (int k = 0; k < i; k++) s -= L[i * ld + k] * x[k];
        x[i] = s / L[i * ld + i];
    }
    for (int i = n - 1; i >= 0; i--) {
        double s = x[i];
        for (int k = i + 1; k < n; k++) s -= L[k * ld + i] * x[k];
        x[i] = s / L[i * ld + i];
    }
}

// --- J^T J from the non-zeros of J ---------------------------------------------

// Column indices of each row's non-zeros (CSR pattern over J's values).
typedef struct pattern {
    size_t *rowptr; // n + 1
    int *col;
    size_t cap;
} pattern;

static int pattern_build(pattern *pt, const gsl_matrix *J)
{
    const size_t n = J->size1, p = J->size2;
    size_t nnz = 0;
    for (size_t r = 0; r < n; r++) {
        const double *row = J->data + r * J->tda;
        for (size_t c = 0; c < p; c++) nnz += row[c] != 0;
    }
    if (nnz > pt->cap) {
        int *col = realloc(pt->col, (nnz ? nnz : 1) * sizeof *col);
        if (!col) return GSL_ENOMEM;
        pt->col = col;
        pt->cap = nnz;
    }
    size_t k = 0;
    for (size_t r = 0; r < n; r++) {
        pt->rowptr[r] = k;
        const double *row = J->data + r * J->tda;
        for (size_t c = 0; c < p; c++)
            if (row[c] != 0) pt->col[k++] = (int)c;
    }
    pt->rowptr[n] = k;
    return GSL_SUCCESS;
}

// Full symmetric J^T J (p x p, row-major).
static void pattern_jtj(const pattern *pt, const gsl_matrix *J, double *A)
{
    const size_t n = J->size1, p = J->size2;
    memset(A, 0, p * p * sizeof *A);
    for (size_t r = 0; r < n; r++) {
        const double *row = J->data + r * J->tda;
        for (size_t a = pt->rowptr[r]; a < pt->rowptr[r + 1]; a++) {
            const int i = pt->col[a];
            const double v = row[i];
            double *Ai = A + (size_t)i * p;
            for (size_t b = a; b < pt->rowptr[r + 1]; b++) Ai[pt->col[b]] += v * row[pt->col[b]];
        }
    }
    for (size_t i = 0; i < p; i++) // the pattern's columns ascend: the upper triangle is filled
        for (size_t j = 0; j < i; j++) A[i * p + j] = A[j * p + i];
}

// b = J^T f.
static void pattern_jtf(const pattern *pt, const gsl_matrix *J, const gsl_vector *f, double *b)
{
    memset(b, 0, J->size2 * sizeof *b);
    for (size_t r = 0; r < J->size1; r++) {
        const double *row = J->data + r * J->tda;
        const double fr = gsl_vector_get(f, r);
        for (size_t a = pt->rowptr[r]; a < pt->rowptr[r + 1]; a++) b[pt->col[a]] += row[pt->col[a]] * fr;
    }
}

// --- the solver ----------------------------------------------------------------

enum { PATH_ARROW, PATH_DENSE, PATH_MODIFIED };

typedef struct block_state {
    size_t n, p;
    pattern pt;
    double *jtj;        // p x p
    double *M;          // p x p: J^T J + mu D^T D, factored in place
    double *E;          // p x np: rows of the nuisance columns, D_b^-1 B_b^T
    double *S;          // np x np: the globals' Schur complement, factored
    double *b, *y;      // p
    dz_lsq_layout lay;  // copied at init; lay.np < 0: no usable layout
    bool arrow;         // J^T J has the arrow shape of lay
    int path;
    gsl_matrix_view Mv; // M as a GSL matrix (modified Cholesky)
    gsl_permutation *perm;
    gsl_vector *Ediag;
} block_state;

static void block_free(void *vstate)
{
    block_state *s = vstate;
    if (!s) return;
    free(s->pt.rowptr);
    free(s->pt.col);
    free(s->jtj);
    free(s->M);
    free(s->E);
    free(s->S);
    free(s->b);
    free(s->y);
    if (s->perm) gsl_permutation_free(s->perm);
    if (s->Ediag) gsl_vector_free(s->Ediag);
    free(s);
}

static void *block_alloc(const size_t n, const size_t p)
{
    block_state *s = calloc(1, sizeof *s);
    if (!s) return NULL;
    s->n = n;
    s->p = p;
    s->pt.rowptr = malloc((n + 1) * sizeof *s->pt.rowptr);
    s->jtj = malloc(p * p * sizeof *s->jtj);
    s->M = malloc(p * p * sizeof *s->M);
    s->E = malloc(p * p * sizeof *s->E);
    s->S = malloc(p * p * sizeof *s->S);
    s->b = malloc(p * sizeof *s->b);
    s->y = malloc(p * sizeof *s->y);
    s->perm = gsl_permutation_alloc(p);
    s->Ediag = gsl_vector_alloc(p);
    if (!s->pt.rowptr || !s->jtj || !s->M || !s->E || !s->S || !s->b || !s->y || !s->perm || !s->Ediag) {
        block_free(s);
        return NULL;
    }
    s->Mv = gsl_matrix_view_array(s->M, p, p);
    return s;
}

// Whether the layout covers the columns and J^T J vanishes between blocks.
static bool arrow_holds(const block_state *s)
{
    const dz_lsq_layout *L = &s->lay;
    const int p = (int)s->p;
    if (L->np < 0 || L->np > p || !L->start || L->start[0] != L->np || L->start[L->nblocks] != p) return false;
    for (int b = 0; b < L->nblocks; b++)
        if (L->start[b + 1] < L->start[b]) return false;
    for (int b = 0; b < L->nblocks; b++)
        for (int i = L->start[b]; i < L->start[b + 1]; i++)
            for (int j = L->start[b + 1]; j < p; j++)
                if (s->jtj[(size_t)i * s->p + (size_t)j] != 0) return false;
    return true;
}

static int block_init(const void *vtrust_state, void *vstate)
{
    const gsl_multifit_nlinear_trust_state *ts = vtrust_state;
    block_state *s = vstate;
    int st = pattern_build(&s->pt, ts->J);
    if (st) return st;
    pattern_jtj(&s->pt, ts->J, s->jtj);
    const dz_lsq_layout *L = ts->fdf && ts->fdf->params ? (const dz_lsq_layout *)ts->fdf->params : NULL;
    s->lay = L ? *L : (dz_lsq_layout){.np = -1};
    s->arrow = arrow_holds(s);
    return GSL_SUCCESS;
}

// Factors M (= J^T J + mu D^T D) by blocks: each nuisance block D_b, the
// border E_b = D_b^-1 B_b^T, and the globals' Schur complement
// S = A - sum_b B_b E_b. Non-zero when a block is not positive definite.
static int factor_arrow(block_state *s)
{
    const int p = (int)s->p, np = s->lay.np;
    for (int i = 0; i < np; i++)
        for (int j = 0; j < np; j++) s->S[i * np + j] = s->M[(size_t)i * s->p + (size_t)j];
    for (int b = 0; b < s->lay.nblocks; b++) {
        const int c0 = s->lay.start[b], k = s->lay.start[b + 1] - c0;
        if (k == 0) continue;
        double *D = s->M + (size_t)c0 * s->p + (size_t)c0;
        if (chol(D, k, p)) return 1;
        for (int j = 0; j < np; j++) { // column j of E_b: D_b^-1 (row j of the border)
            double e[8], *ev = k <= 8 ? e : s->y;
            for (int c = 0; c < k; c++) ev[c] = s->M[(size_t)j * s->p + (size_t)(c0 + c)];
            chol_solve(D, k, p, ev);
            for (int c = 0; c < k; c++) s->E[(size_t)(c0 + c) * (size_t)np + (size_t)j] = ev[c];
        }
        for (int i = 0; i < np; i++)
            for (int j = 0; j <= i; j++) {
                double t = 0;
                for (int c = 0; c < k; c++) t += s->M[(size_t)i * s->p + (size_t)(c0 + c)] * s->E[(size_t)(c0 + c) * (size_t)np + (size_t)j];
                s->S[i * np + j] -= t;
            }
    }
    return np > 0 ? chol(s->S, np, np) : 0;
}

// M = J^T J + mu D^T D (each factorisation overwrites M in place).
static void damped(block_state *s, const gsl_multifit_nlinear_trust_state *ts, double mu)
{
    const size_t p = s->p;
    memcpy(s->M, s->jtj, p * p * sizeof *s->M);
    for (size_t i = 0; i < p; i++) {
        double d = gsl_vector_get(ts->diag, i);
        s->M[i * p + i] += mu * d * d;
    }
}

static int block_presolve(const double mu, const void *vtrust_state, void *vstate)
{
    const gsl_multifit_nlinear_trust_state *ts = vtrust_state;
    block_state *s = vstate;
    const size_t p = s->p;
    damped(s, ts, mu);
    if (s->arrow && factor_arrow(s) == 0) {
        s->path = PATH_ARROW;
        return GSL_SUCCESS;
    }
    // Densely: the arrow did not hold, or a block is numerically singular.
    damped(s, ts, mu);
    if (chol(s->M, (int)p, (int)p) == 0) {
        s->path = PATH_DENSE;
        return GSL_SUCCESS;
    }
    // Not positive definite in floating point (mu = 0 on a rank-deficient
    // Jacobian): the modified Cholesky factorisation, as GSL's mcholesky solver.
    damped(s, ts, mu);
    s->path = PATH_MODIFIED;
    return gsl_linalg_mcholesky_decomp(&s->Mv.matrix, s->perm, s->Ediag);
}

static int block_solve(const gsl_vector *f, gsl_vector *x, const void *vtrust_state, void *vstate)
{
    const gsl_multifit_nlinear_trust_state *ts = vtrust_state;
    block_state *s = vstate;
    const int p = (int)s->p, np = s->lay.np;
    pattern_jtf(&s->pt, ts->J, f, s->b);
    if (s->path == PATH_MODIFIED) {
        gsl_vector_view bv = gsl_vector_view_array(s->b, s->p);
        int st = gsl_linalg_mcholesky_solve(&s->Mv.matrix, s->perm, &bv.vector, x);
        gsl_vector_scale(x, -1.0);
        return st;
    }
    if (s->path == PATH_DENSE) {
        chol_solve(s->M, p, p, s->b);
    } else {
        // y_b = D_b^-1 b_b; S x_g = b_g - sum_b B_b y_b; x_b = y_b - E_b x_g.
        double *xg = s->y;
        for (int i = 0; i < np; i++) xg[i] = s->b[i];
        for (int bl = 0; bl < s->lay.nblocks; bl++) {
            const int c0 = s->lay.start[bl], k = s->lay.start[bl + 1] - c0;
            if (k == 0) continue;
            chol_solve(s->M + (size_t)c0 * s->p + (size_t)c0, k, p, s->b + c0);
            for (int i = 0; i < np; i++)
                for (int c = 0; c < k; c++) xg[i] -= s->M[(size_t)i * s->p + (size_t)(c0 + c)] * s->b[c0 + c];
        }
        if (np > 0) chol_solve(s->S, np, np, xg);
        for (int c = np; c < p; c++) {
            double t = 0;
            for (int j = 0; j < np; j++) t += s->E[(size_t)c * (size_t)np + (size_t)j] * xg[j];
            s->b[c] -= t;
        }
        for (int i = 0; i < np; i++) s->b[i] = xg[i];
    }
    for (int i = 0; i < p; i++) gsl_vector_set(x, (size_t)i, -s->b[i]);
    return GSL_SUCCESS;
}

// Reciprocal condition number, estimated from the factor's pivots (squared:
// the factor is of J^T J + mu D^T D).
static int block_rcond(double *rcond, void *vstate)
{
    const block_state *s = vstate;
    double lo = INFINITY, hi = 0;
    for (size_t i = 0; i < s->p; i++) {
        double d = fabs(s->M[i * s->p + i]);
        if (s->path == PATH_ARROW && (int)i < s->lay.np) d = fabs(s->S[i * (size_t)s->lay.np + i]);
        lo = d < lo ? d : lo;
        hi = d > hi ? d : hi;
    }
    *rcond = hi > 0 ? (lo / hi) * (lo / hi) : 0;
    return GSL_SUCCESS;
}

static const gsl_multifit_nlinear_solver block_solver = {
    "tailbeat block-arrow normal equations", block_alloc, block_init, block_presolve, block_solve, block_rcond, block_free,
};

const gsl_multifit_nlinear_solver *dz_lsq_block_solver = &block_solver;

// --- covariance ------------------------------------------------------------------

// Block of each row: that of its nuisance columns (-1: globals only), -2
// when it touches two blocks or the layout does not cover the columns.
static int row_block(const pattern *pt, size_t r, const dz_lsq_layout *L, const int *col_block)
{
    int b = -1;
    for (size_t a = pt->rowptr[r]; a < pt->rowptr[r + 1]; a++) {
        int c = pt->col[a];
        if (c < L->np) continue;
        if (b >= 0 && col_block[c] != b) return -2;
        b = col_block[c];
    }
    return b;
}

// C with C^T C = J^T J, by orthogonal transformations only: each block's
// rows (its nuisance columns and the globals) reduced to their triangular
// factor by Householder QR, stacked. NULL (use J itself) when the layout does
// not hold or memory is short.
static gsl_matrix *compress(const pattern *pt, const gsl_matrix *J, const dz_lsq_layout *L)
{
    const size_t n = J->size1, p = J->size2;
    const int np = L->np, nb = L->nblocks;
    if (np < 0 || np > (int)p || !L->start || L->start[0] != np || L->start[nb] != (int)p) return NULL;
    int *col_block = malloc(p * sizeof *col_block), *rb = malloc(n * sizeof *rb), *cnt = calloc((size_t)nb + 1, sizeof *cnt);
    gsl_matrix *C = NULL;
    bool ok = col_block && rb && cnt;
    for (int b = 0; ok && b < nb; b++)
        for (int c = L->start[b]; c < L->start[b + 1]; c++) col_block[c] = b;
    size_t crow = 0;
    for (size_t r = 0; ok && r < n; r++) {
        rb[r] = row_block(pt, r, L, col_block);
        ok = rb[r] > -2;
        if (ok) cnt[rb[r] + 1]++;
    }
    for (int g = 0; ok && g <= nb; g++) { // group 0: globals only; g: block g - 1
        int w = np + (g ? L->start[g] - L->start[g - 1] : 0);
        crow += (size_t)(cnt[g] < w ? cnt[g] : w);
    }
    if (ok) C = gsl_matrix_calloc(crow ? crow : 1, p);
    ok = ok && C;
    size_t out = 0;
    for (int g = 0; ok && g <= nb; g++) {
        const int k = g ? L->start[g] - L->start[g - 1] : 0, w = np + k, c0 = g ? L->start[g - 1] : 0;
        if (cnt[g] == 0 || w == 0) continue;
        gsl_matrix *A = gsl_matrix_alloc((size_t)cnt[g], (size_t)w);
        gsl_vector *tau = gsl_vector_alloc((size_t)(cnt[g] < w ? cnt[g] : w));
        if (!A || !tau) ok = false;
        for (size_t r = 0, i = 0; ok && r < n; r++) {
            if (rb[r] + 1 != g) continue;
            const double *row = J->data + r * J->tda;
            for (int c = 0; c < k; c++) gsl_matrix_set(A, i, (size_t)c, row[c0 + c]);
            for (int c = 0; c < np; c++) gsl_matrix_set(A, i, (size_t)(k + c), row[c]);
            i++;
        }
        if (ok && gsl_linalg_QR_decomp(A, tau) != GSL_SUCCESS) ok = false;
        const int nr = cnt[g] < w ? cnt[g] : w;
        for (int i = 0; ok && i < nr; i++, out++)
            for (int j = i; j < w; j++) {
                double v = gsl_matrix_get(A, (size_t)i, (size_t)j);
                gsl_matrix_set(C, out, (size_t)(j < k ? c0 + j : j - k), v);
            }
        if (A) gsl_matrix_free(A);
        if (tau) gsl_vector_free(tau);
    }
    free(col_block);
    free(rb);
    free(cnt);
    if (!ok && C) {
        gsl_matrix_free(C);
        C = NULL;
    }
    return C;
}

int dz_lsq_covar(const gsl_matrix *J, const dz_lsq_layout *layout, double epsrel, gsl_matrix *jtj, gsl_matrix *cov)
{
    const size_t n = J->size1, p = J->size2;
    pattern pt = {.rowptr = malloc((n + 1) * sizeof *pt.rowptr)};
    double *A = malloc(p * p * sizeof *A);
    int st = pt.rowptr && A ? pattern_build(&pt, J) : GSL_ENOMEM;
    if (st == GSL_SUCCESS) {
        pattern_jtj(&pt, J, A);
        for (size_t i = 0; i < p; i++)
            for (size_t j = 0; j < p; j++) gsl_matrix_set(jtj, i, j, A[i * p + j]);
        gsl_matrix *C = layout ? compress(&pt, J, layout) : NULL;
        st = gsl_multifit_nlinear_covar(C ? C : J, epsrel, cov);
        if (C) gsl_matrix_free(C);
    }
    free(pt.rowptr);
    free(pt.col);
    free(A);
    return st;
}
