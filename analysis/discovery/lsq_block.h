// The linear algebra of the discovery fits (private to analysis/): a linear
// solver for GSL's trust-region least squares (gsl_multifit_nlinear) that
// uses the shape of the fits' Jacobian, and the covariance at the solution.
//
// The fits' parameters are a few global ones (coefficients shared by every
// trial) followed by blocks of per-trial nuisances (a trial's phase and
// initial velocities move that trial's residuals only). J^T J is then an
// arrow: a dense global corner, a border, and a block diagonal. The solver
// forms J^T J from J's non-zeros and solves the Levenberg-Marquardt systems
// (J^T J + mu D^T D) dx = -J^T f by the Schur complement of the blocks: the
// same step as GSL's QR solver, in O(rows x nonzeros per row) instead of
// O(rows x columns^2) for the Householder QR of the whole Jacobian.
#ifndef TB_LSQ_BLOCK_H
#define TB_LSQ_BLOCK_H

#include <gsl/gsl_matrix.h>
#include <gsl/gsl_multifit_nlinear.h>

// Column layout of a fit: columns [0, np) are global; nuisance block b is
// columns [start[b], start[b + 1]), with start[0] = np and start[nblocks] the
// number of columns. A layout that does not hold (or a J^T J with entries
// between two blocks) is solved densely instead: the result is the same.
typedef struct dz_lsq_layout {
    int np;
    int nblocks;
    const int *start; // nblocks + 1 entries
} dz_lsq_layout;

// The solver for gsl_multifit_nlinear_parameters.solver. The fdf's `params`
// must point to a struct whose first member is a dz_lsq_layout.
extern const gsl_multifit_nlinear_solver *dz_lsq_block_solver;

// J^T J (p x p) from J's non-zeros, and the covariance (J^T J)^-1 of
// gsl_multifit_nlinear_covar (QR with column pivoting; the columns beyond
// the numerical rank, pivot below epsrel times the first, get zero rows and
// columns), computed from a compressed J: each block's rows reduced to their
// triangular factor first (with layout NULL, or one that does not hold, from
// J itself). Returns a GSL status.
int dz_lsq_covar(const gsl_matrix *J, const dz_lsq_layout *layout, double epsrel, gsl_matrix *jtj, gsl_matrix *cov);

#endif
