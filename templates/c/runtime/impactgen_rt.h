/*
 * impactgen's C runtime: the internal base of every runtime file.
 *
 * IMPACTGEN_RT is the linkage of the runtime's functions. A generated NAME.c defines it as
 * static and pastes the runtime files it needs into its one translation unit, so that every model
 * carries a private copy and the libraries of several models link into one program without a
 * clash. Compiled on its own (tests/c/test_runtime.c), the runtime keeps external linkage.
 */
#ifndef IMPACTGEN_RT_H
#define IMPACTGEN_RT_H

#ifndef IMPACTGEN_RT
#define IMPACTGEN_RT
#endif

/* The helpers of the printed expressions (impactgen/runtime/codegen.py's CPrinter and _zeros):
 * static inline, so that a model that prints neither carries no unused function. */

/* 0.0 iff every x[i] is finite: x * 0.0 is +-0 for a finite x and NaN for an infinite or NaN
 * one, and a sum of signed zeros is a zero. One branch for a whole array, deferred to the
 * function's exits (the checks of every input element used to run first, and their values then
 * had to be kept across the libm calls; issue 15 section 4). */
static inline double impactgen_zeros_(const double *x, int n)
{
    double s0 = 0.0, s1 = 0.0;
    int i;
    for (i = 0; i + 2 <= n; i += 2) {
        s0 += x[i] * 0.0;
        s1 += x[i + 1] * 0.0;
    }
    if (i < n) {
        s0 += x[i] * 0.0;
    }
    return s0 + s1;
}

/* max(a, b) of the guard tolerance's scale 1 + max|q_i| (derive/tolerances.py): a branch, not
 * libm's fmax (a call); a NaN argument is caught by the function's input check. */
static inline double impactgen_max_(double a, double b)
{
    return a > b ? a : b;
}

#endif /* IMPACTGEN_RT_H */
