// Static C (see nonfinite.c): NAME_odmd.h after its banner.
/* Online DMD on the agent (docs/online_dmd.md of geoswarm): A = Y X⁺ by rank-1 recursive least
 * squares with forgetting factor rho. No malloc; state size GS_ODMD_N
 * (define it before including this header to change it; default 2). */
#ifndef GS_ODMD_H
#define GS_ODMD_H

#include "gs.h"

#ifdef __cplusplus
extern "C" {
#endif

#ifndef GS_ODMD_N
#define GS_ODMD_N 2
#endif

typedef struct {
    gs_real A[GS_ODMD_N * GS_ODMD_N];
    gs_real P[GS_ODMD_N * GS_ODMD_N];
    gs_real rho;
} gs_odmd;

/* Batch start from k snapshot pairs, X and Y row-major n x k:
 * P = (X L X^T)^-1 / rho, A = Y L X^T (X L X^T)^-1, L = diag(rho^(k-1), ..., 1).
 * Returns 0, 1 when X L X^T is singular (fewer than n informative snapshots), 2 when not finite. */
int gs_odmd_init(gs_odmd *m, const gs_real *X, const gs_real *Y, int k, gs_real rho);
/* y = A x */
void gs_odmd_predict(const gs_odmd *m, const gs_real *x, gs_real *y);
/* gamma = 1/(1 + x^T P x); A += gamma (y - A x) x^T P; P = (P - gamma P x x^T P) / rho. Non-zero if not finite. */
int gs_odmd_update(gs_odmd *m, const gs_real *x, const gs_real *y);
/* 2-norm condition number of the symmetric P (cyclic Jacobi eigenvalues). */
gs_real gs_odmd_cond(const gs_odmd *m);

#ifdef __cplusplus
}
#endif

#endif /* GS_ODMD_H */
