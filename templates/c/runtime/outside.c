// Static C (see nonfinite.c). Needs GS_OUTSIDE, the return code of a point outside the domain (NAME.h).
/* Outside the domain: every output is NaN (a caller that ignores the code still sees it). */
static int gs_outside(gs_real *out, int len)
{
    volatile gs_real zero = 0;  /* volatile: a run-time 0/0, not a constant the compiler warns about */
    int i;
    for (i = 0; i < len; ++i) out[i] = zero / zero;
    return GS_OUTSIDE;
}
