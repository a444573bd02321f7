// Static C (see nonfinite.c): the body of NAME_odmd.c after its includes and real-type macros (GS_LIT,
// GS_SQRT, GS_FABS). The #include of a sibling .c is inlined at emit, so the folder stays self-contained.
#define GS_ON GS_ODMD_N
#ifdef GS_REAL_FLOAT
#define GS_ODMD_EPS GS_LIT(1e-6)
#else
#define GS_ODMD_EPS GS_LIT(1e-13)
#endif

#include "nonfinite.c"

/* Gauss-Jordan with partial pivoting; a is destroyed. Returns 1 when a is singular. */
static int gs_odmd_invert(gs_real *a, gs_real *inv)
{
    int i, j, c, piv;
    gs_real scale = 0;
    for (i = 0; i < GS_ON * GS_ON; ++i) {
        if (GS_FABS(a[i]) > scale) scale = GS_FABS(a[i]);
        inv[i] = 0;
    }
    for (i = 0; i < GS_ON; ++i) inv[i * GS_ON + i] = 1;
    for (c = 0; c < GS_ON; ++c) {
        gs_real d;
        piv = c;
        for (i = c + 1; i < GS_ON; ++i)
            if (GS_FABS(a[i * GS_ON + c]) > GS_FABS(a[piv * GS_ON + c])) piv = i;
        if (!(GS_FABS(a[piv * GS_ON + c]) > GS_ODMD_EPS * scale)) return 1;
        for (j = 0; j < GS_ON && piv != c; ++j) {
            gs_real t = a[c * GS_ON + j];
            a[c * GS_ON + j] = a[piv * GS_ON + j];
            a[piv * GS_ON + j] = t;
            t = inv[c * GS_ON + j];
            inv[c * GS_ON + j] = inv[piv * GS_ON + j];
            inv[piv * GS_ON + j] = t;
        }
        d = a[c * GS_ON + c];
        for (j = 0; j < GS_ON; ++j) {
            a[c * GS_ON + j] /= d;
            inv[c * GS_ON + j] /= d;
        }
        for (i = 0; i < GS_ON; ++i) {
            gs_real f = a[i * GS_ON + c];
            if (i == c) continue;
            for (j = 0; j < GS_ON; ++j) {
                a[i * GS_ON + j] -= f * a[c * GS_ON + j];
                inv[i * GS_ON + j] -= f * inv[c * GS_ON + j];
            }
        }
    }
    return 0;
}

int gs_odmd_init(gs_odmd *m, const gs_real *X, const gs_real *Y, int k, gs_real rho)
{
    gs_real C[GS_ON * GS_ON], B[GS_ON * GS_ON], Ci[GS_ON * GS_ON];
    gs_real w = 1;
    int i, j, t;
    for (i = 0; i < GS_ON * GS_ON; ++i) C[i] = B[i] = 0;
    for (t = k - 1; t >= 0; --t) {
        for (i = 0; i < GS_ON; ++i)
            for (j = 0; j < GS_ON; ++j) {
                C[i * GS_ON + j] += w * X[i * k + t] * X[j * k + t];
                B[i * GS_ON + j] += w * Y[i * k + t] * X[j * k + t];
            }
        w *= rho;
    }
    if (gs_odmd_invert(C, Ci) != 0) return 1;
    for (i = 0; i < GS_ON; ++i)  /* exactly symmetric; the rank-1 updates then keep it so */
        for (j = i + 1; j < GS_ON; ++j) {
            const gs_real s = (Ci[i * GS_ON + j] + Ci[j * GS_ON + i]) / 2;
            Ci[i * GS_ON + j] = s;
            Ci[j * GS_ON + i] = s;
        }
    for (i = 0; i < GS_ON; ++i)
        for (j = 0; j < GS_ON; ++j) {
            gs_real s = 0;
            for (t = 0; t < GS_ON; ++t) s += B[i * GS_ON + t] * Ci[t * GS_ON + j];
            m->A[i * GS_ON + j] = s;
            m->P[i * GS_ON + j] = Ci[i * GS_ON + j] / rho;
        }
    m->rho = rho;
    return (gs_nonfinite(m->A, GS_ON * GS_ON) || gs_nonfinite(m->P, GS_ON * GS_ON)) ? 2 : 0;
}

void gs_odmd_predict(const gs_odmd *m, const gs_real *x, gs_real *y)
{
    int i, j;
    for (i = 0; i < GS_ON; ++i) {
        gs_real s = 0;
        for (j = 0; j < GS_ON; ++j) s += m->A[i * GS_ON + j] * x[j];
        y[i] = s;
    }
}

/* Two layouts of the same update, chosen by the size: up to 8 the loops are short and a single sum of the
 * new values is cheapest (a microcontroller); above, every loop runs along contiguous rows in independent
 * lanes, which the compiler vectorises (one long chain of dependent additions would not). Either way P stays
 * exactly symmetric, and the new A and P are tested through a sum of their values, finite exactly when they
 * all are (unless finite values overflow it: then each value is tested). */
int gs_odmd_update(gs_odmd *m, const gs_real *x, const gs_real *y)
{
    gs_real Px[GS_ON], e[GS_ON], g = 1, sum = 0;
    const gs_real irho = 1 / m->rho;  /* a product per entry, as the Python update does, not a division */
    int i, j;
    for (i = 0; i < GS_ON; ++i) {
        Px[i] = 0;
        e[i] = y[i];
    }
    /* Px as a sum of the columns of P (its rows, P being symmetric); A x by columns too when small, else by
     * rows in four partial sums (a column of A is strided). */
    for (j = 0; j < GS_ON; ++j) {
        const gs_real xj = x[j];
        for (i = 0; i < GS_ON; ++i) {
            Px[i] += m->P[j * GS_ON + i] * xj;
#if GS_ON <= 8
            e[i] -= m->A[i * GS_ON + j] * xj;
#endif
        }
    }
#if GS_ON > 8
    for (i = 0; i < GS_ON; ++i) {
        const gs_real *a = m->A + i * GS_ON;
        gs_real r[4] = {0, 0, 0, 0};
        for (j = 0; j + 4 <= GS_ON; j += 4) {
            r[0] += a[j] * x[j];
            r[1] += a[j + 1] * x[j + 1];
            r[2] += a[j + 2] * x[j + 2];
            r[3] += a[j + 3] * x[j + 3];
        }
        for (; j < GS_ON; ++j) r[0] += a[j] * x[j];
        e[i] -= (r[0] + r[1]) + (r[2] + r[3]);
    }
#endif
    for (i = 0; i < GS_ON; ++i) g += x[i] * Px[i];
    g = 1 / g;
#if GS_ON <= 8
    for (i = 0; i < GS_ON; ++i) {
        const gs_real ge = g * e[i], gp = g * Px[i];
        for (j = 0; j < GS_ON; ++j) m->A[i * GS_ON + j] += ge * Px[j];
        /* one value for each pair (i, j), (j, i) */
        for (j = i; j < GS_ON; ++j) {
            const gs_real v = (m->P[i * GS_ON + j] - gp * Px[j]) * irho;
            m->P[i * GS_ON + j] = v;
            m->P[j * GS_ON + i] = v;
        }
    }
    for (i = 0; i < GS_ON * GS_ON; ++i) sum += m->A[i] + m->P[i];
#else
    {
        gs_real col[GS_ON];
        for (j = 0; j < GS_ON; ++j) col[j] = 0;
        for (i = 0; i < GS_ON; ++i) {
            const gs_real ge = g * e[i], pi = Px[i];
            gs_real *a = m->A + i * GS_ON, *q = m->P + i * GS_ON;
            /* whole rows: Px_i Px_j = Px_j Px_i is one product, rounded once, so row j gets the same values */
            for (j = 0; j < GS_ON; ++j) {
                a[j] += ge * Px[j];
                q[j] = (q[j] - g * (pi * Px[j])) * irho;
                col[j] += a[j] + q[j];
            }
        }
        for (j = 0; j < GS_ON; ++j) sum += col[j];
    }
#endif
    if (sum - sum == 0) return 0;
    return gs_nonfinite(m->A, GS_ON * GS_ON) || gs_nonfinite(m->P, GS_ON * GS_ON);
}

gs_real gs_odmd_cond(const gs_odmd *m)
{
    gs_real a[GS_ON * GS_ON], lo, hi;
    int i, j, p, q, sweep;
    for (i = 0; i < GS_ON * GS_ON; ++i) a[i] = m->P[i];
    for (sweep = 0; sweep < 60; ++sweep) {
        gs_real off = 0, diag = 0;
        for (p = 0; p < GS_ON; ++p) {
            diag += a[p * GS_ON + p] * a[p * GS_ON + p];
            for (q = p + 1; q < GS_ON; ++q) off += a[p * GS_ON + q] * a[p * GS_ON + q];
        }
        if (!(off > GS_ODMD_EPS * GS_ODMD_EPS * diag)) break;
        for (p = 0; p < GS_ON; ++p)
            for (q = p + 1; q < GS_ON; ++q) {
                gs_real apq = a[p * GS_ON + q], theta, t, c, s;
                if (apq == 0) continue;
                theta = (a[q * GS_ON + q] - a[p * GS_ON + p]) / (2 * apq);
                t = (theta >= 0 ? 1 : -1) / (GS_FABS(theta) + GS_SQRT(theta * theta + 1));
                c = 1 / GS_SQRT(t * t + 1);
                s = t * c;
                for (j = 0; j < GS_ON; ++j) {  /* rows p, q */
                    gs_real ap = a[p * GS_ON + j], aq = a[q * GS_ON + j];
                    a[p * GS_ON + j] = c * ap - s * aq;
                    a[q * GS_ON + j] = s * ap + c * aq;
                }
                for (j = 0; j < GS_ON; ++j) {  /* columns p, q */
                    gs_real ap = a[j * GS_ON + p], aq = a[j * GS_ON + q];
                    a[j * GS_ON + p] = c * ap - s * aq;
                    a[j * GS_ON + q] = s * ap + c * aq;
                }
            }
    }
    lo = hi = GS_FABS(a[0]);
    for (i = 1; i < GS_ON; ++i) {
        gs_real v = GS_FABS(a[i * GS_ON + i]);
        if (v < lo) lo = v;
        if (v > hi) hi = v;
    }
    return hi / lo;
}
