/* The static C of templates/c/runtime/ on its own, without a generated folder: one translation unit that
 * includes every runtime file and runs the commands read from stdin, one per line:
 *   nonfinite LEN v...            -> "nonfinite R"
 *   outside LEN                   -> "outside RC NANS"
 *   signature NEG g[DIM*DIM]      -> "signature R"      (gs_signature_ok with NEG negative eigenvalues)
 *   init K RHO X[N*K] Y[N*K]      -> "init RC A[N*N] P[N*N]"   (X, Y row-major N x K)
 *   update x[N] y[N]              -> "update RC A[N*N] P[N*N]"
 *   predict x[N]                  -> "predict y[N]"
 *   cond                          -> "cond C"
 * tests/test_c_runtime.py writes the commands and checks every answer against NumPy. */
#include <stdio.h>
#include <string.h>

#include "gs.h"
#include "odmd.h"

static int gs_test_neg;  /* what the emitter writes for GS_SIGNATURE_NEG: here chosen per command */
#define GS_SIGNATURE_NEG gs_test_neg

#include "odmd.c" /* inlines nonfinite.c */
#include "outside.c"
#include "signature.c"

#define MAXK 64
#define MAXLEN 64

static gs_real get(void)
{
    double v = 0;
    if (scanf("%lf", &v) != 1) v = 0;
    return (gs_real)v;
}

static void put(const gs_real *v, int len)
{
    int i;
    for (i = 0; i < len; ++i) printf(" %.17g", (double)v[i]);
}

static void model(const char *what, int rc, const gs_odmd *m)
{
    printf("%s %d", what, rc);
    put(m->A, GS_ODMD_N * GS_ODMD_N);
    put(m->P, GS_ODMD_N * GS_ODMD_N);
    printf("\n");
}

static int count(int most)
{
    int len = 0;
    if (scanf("%d", &len) != 1 || len < 0 || len > most) return -1;
    return len;
}

int main(void)
{
    static gs_odmd m;
    static gs_real X[GS_ODMD_N * MAXK], Y[GS_ODMD_N * MAXK];
    gs_real v[MAXLEN], g[GS_DIM * GS_DIM], x[GS_ODMD_N], y[GS_ODMD_N];
    char cmd[16];
    int i, len;
    while (scanf("%15s", cmd) == 1) {
        if (strcmp(cmd, "nonfinite") == 0 && (len = count(MAXLEN)) >= 0) {
            for (i = 0; i < len; ++i) v[i] = get();
            printf("nonfinite %d\n", gs_nonfinite(v, len));
        } else if (strcmp(cmd, "outside") == 0 && (len = count(MAXLEN)) >= 0) {
            int rc = gs_outside(v, len), nans = 0;
            for (i = 0; i < len; ++i) nans += v[i] != v[i];
            printf("outside %d %d\n", rc, nans);
        } else if (strcmp(cmd, "signature") == 0 && (gs_test_neg = count(GS_DIM)) >= 0) {
            for (i = 0; i < GS_DIM * GS_DIM; ++i) g[i] = get();
            printf("signature %d\n", gs_signature_ok(g));
        } else if (strcmp(cmd, "init") == 0 && (len = count(MAXK)) >= 0) {
            const gs_real rho = get();
            for (i = 0; i < GS_ODMD_N * len; ++i) X[i] = get();
            for (i = 0; i < GS_ODMD_N * len; ++i) Y[i] = get();
            model("init", gs_odmd_init(&m, X, Y, len, rho), &m);
        } else if (strcmp(cmd, "update") == 0) {
            for (i = 0; i < GS_ODMD_N; ++i) x[i] = get();
            for (i = 0; i < GS_ODMD_N; ++i) y[i] = get();
            model("update", gs_odmd_update(&m, x, y), &m);
        } else if (strcmp(cmd, "predict") == 0) {
            for (i = 0; i < GS_ODMD_N; ++i) x[i] = get();
            gs_odmd_predict(&m, x, y);
            printf("predict");
            put(y, GS_ODMD_N);
            printf("\n");
        } else if (strcmp(cmd, "cond") == 0) {
            printf("cond %.17g\n", (double)gs_odmd_cond(&m));
        } else {
            printf("bad command %s\n", cmd);
            return 1;
        }
    }
    return 0;
}
