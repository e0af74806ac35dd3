/* mpc_linalg.h: the small dense linear algebra the MPC step (mpc_step.c: the exact tension
 * projection) and its Riccati QP solver (mpc_lqp.c) share, one source included by both with NW
 * defined (static in each). (Copied by wdpss_opt.codegen.mpc_step; do not edit, regenerate
 * instead.)
 *
 * mpc_invert: B = A^{-1} for an NW x NW matrix, Gauss-Jordan elimination with partial
 * pivoting; returns 1 if A is singular. Written for column-major storage, it inverts a
 * row-major matrix as well: read row-major, A is A^T, and (A^T)^{-1} = (A^{-1})^T is A^{-1}
 * read row-major. */
#ifndef MPC_LINALG_H
#define MPC_LINALG_H
#include <math.h>

static int mpc_invert(const double *A, double *B)
{
    double a[NW][2 * NW];
    int i, j, k;
    for (i = 0; i < NW; ++i) {
        for (j = 0; j < NW; ++j) {
            a[i][j] = A[i + NW * j];
            a[i][NW + j] = i == j ? 1.0 : 0.0;
        }
    }
    for (k = 0; k < NW; ++k) {
        int p = k;
        double piv;
        for (i = k + 1; i < NW; ++i) {
            if (fabs(a[i][k]) > fabs(a[p][k])) {
                p = i;
            }
        }
        if (!(fabs(a[p][k]) > 0.0)) {
            return 1;
        }
        if (p != k) {
            for (j = 0; j < 2 * NW; ++j) {
                double tmp = a[k][j];
                a[k][j] = a[p][j];
                a[p][j] = tmp;
            }
        }
        piv = a[k][k];
        for (j = 0; j < 2 * NW; ++j) {
            a[k][j] /= piv;
        }
        for (i = 0; i < NW; ++i) {
            if (i != k && a[i][k] != 0.0) {
                double fct = a[i][k];
                for (j = 0; j < 2 * NW; ++j) {
                    a[i][j] -= fct * a[k][j];
                }
            }
        }
    }
    for (i = 0; i < NW; ++i) {
        for (j = 0; j < NW; ++j) {
            B[i + NW * j] = a[i][NW + j];
        }
    }
    return 0;
}

/* mpc_chol_solve: M_FF X = R for nr right-hand sides (R: nf x nr, row-major, overwritten), M
 * (NW x NW, symmetric: either storage) positive definite on the index set F (Cholesky); 1 if
 * it is not. */
static int mpc_chol_solve(const double *M, const int *F, int nf, double *R, int nr)
{
    double L[NW][NW];
    int i, j, k, c;
    for (i = 0; i < nf; ++i) {
        for (j = 0; j <= i; ++j) {
            double s = M[F[i] * NW + F[j]];
            for (k = 0; k < j; ++k) {
                s -= L[i][k] * L[j][k];
            }
            if (i == j) {
                if (!(s > 0.0)) {
                    return 1;
                }
                L[i][i] = sqrt(s);
            } else {
                L[i][j] = s / L[j][j];
            }
        }
    }
    for (c = 0; c < nr; ++c) {
        for (i = 0; i < nf; ++i) {
            double s = R[i * nr + c];
            for (k = 0; k < i; ++k) {
                s -= L[i][k] * R[k * nr + c];
            }
            R[i * nr + c] = s / L[i][i];
        }
        for (i = nf - 1; i >= 0; --i) {
            double s = R[i * nr + c];
            for (k = i + 1; k < nf; ++k) {
                s -= L[k][i] * R[k * nr + c];
            }
            R[i * nr + c] = s / L[i][i];
        }
    }
    return 0;
}

#endif /* MPC_LINALG_H */
