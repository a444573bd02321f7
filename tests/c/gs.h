/* Stand-in, under the placeholder prefix, for what the static C of templates/c/runtime/ finds around it
 * in a generated folder: NAME.h's real type and macros, and the real-type macros at the top of NAME.c
 * and NAME_odmd.c. tests/test_c_runtime.py compiles the static files against it, with -DGS_DIM=n
 * -DGS_ODMD_N=n and, for float, -DGS_REAL_FLOAT. */
#ifndef GS_H
#define GS_H

#include <math.h>

#ifdef GS_REAL_FLOAT
typedef float gs_real;
#define GS_LIT(c) c##f
#define GS_SQRT sqrtf
#define GS_FABS fabsf
#else
typedef double gs_real;
#define GS_LIT(c) c
#define GS_SQRT sqrt
#define GS_FABS fabs
#endif

#ifndef GS_DIM
#define GS_DIM 2
#endif
#define GS_OUTSIDE 2

#endif /* GS_H */
