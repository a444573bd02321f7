// Static C (see nonfinite.c). Needs GS_DIM, GS_LIT and GS_SQRT; GS_SIGNATURE_NEG is not a macro of the
// generated folder: the emitter writes the metric's declared number of negative eigenvalues in its place.
/* 1 when the symmetric g has GS_SIGNATURE_NEG negative eigenvalues and none near 0 (its declared
 * signature), by cyclic Jacobi rotations: no pivoting assumption, so off-diagonal metrics work too. */
static int gs_signature_ok(const gs_real *g)
{
    gs_real a[GS_DIM * GS_DIM], big = 0;
    int i, p, q, sweep, neg = 0;
    for (i = 0; i < GS_DIM * GS_DIM; ++i) {
        a[i] = g[i];
        if (!(a[i] - a[i] == 0)) return 0;
    }
    for (sweep = 0; sweep < 50; ++sweep) {
        gs_real off = 0, diag = 0;
        for (p = 0; p < GS_DIM; ++p) {
            diag += a[p * GS_DIM + p] * a[p * GS_DIM + p];
            for (q = p + 1; q < GS_DIM; ++q) off += a[p * GS_DIM + q] * a[p * GS_DIM + q];
        }
        if (!(off > GS_LIT(1e-20) * diag)) break;
        for (p = 0; p < GS_DIM; ++p)
            for (q = p + 1; q < GS_DIM; ++q) {
                gs_real apq = a[p * GS_DIM + q], th, t, c, s;
                int k;
                if (apq == 0) continue;
                th = (a[q * GS_DIM + q] - a[p * GS_DIM + p]) / (2 * apq);
                t = (th >= 0 ? 1 : -1) / ((th >= 0 ? th : -th) + GS_SQRT(th * th + 1));
                c = 1 / GS_SQRT(t * t + 1);
                s = t * c;
                for (k = 0; k < GS_DIM; ++k) {
                    gs_real ap = a[p * GS_DIM + k], aq = a[q * GS_DIM + k];
                    a[p * GS_DIM + k] = c * ap - s * aq;
                    a[q * GS_DIM + k] = s * ap + c * aq;
                }
                for (k = 0; k < GS_DIM; ++k) {
                    gs_real ap = a[k * GS_DIM + p], aq = a[k * GS_DIM + q];
                    a[k * GS_DIM + p] = c * ap - s * aq;
                    a[k * GS_DIM + q] = s * ap + c * aq;
                }
            }
    }
    for (i = 0; i < GS_DIM; ++i) {
        gs_real d = a[i * GS_DIM + i];
        if ((d < 0 ? -d : d) > big) big = d < 0 ? -d : d;
    }
    for (i = 0; i < GS_DIM; ++i) {
        gs_real d = a[i * GS_DIM + i];
        if (!((d < 0 ? -d : d) > GS_LIT(1e-12) * big)) return 0;
        neg += d < 0;
    }
    return neg == GS_SIGNATURE_NEG;
}
