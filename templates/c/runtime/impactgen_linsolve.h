/*
 * impactgen's C runtime: Cholesky solves of the symmetric positive definite systems of the
 * generated code (the mass matrix M(q) in the equations of motion and the runtime solves of the
 * resets, derive/linsolve.py).
 */
#ifndef IMPACTGEN_LINSOLVE_H
#define IMPACTGEN_LINSOLVE_H

#include "impactgen_rt.h"

/* Cholesky factorisation A = L L^T in place (A symmetric positive definite, row-major, n x n):
 * L's strict lower triangle below the diagonal and, on the diagonal, the reciprocals 1 / L_jj, so
 * that the factorisation takes n divisions and the substitutions none (the divisions, not the
 * multiplications, bound a small solve's latency); returns 0 if A is not positive definite
 * (singular, indefinite or not finite). */
IMPACTGEN_RT int impactgen_cholesky_factor(int n, double *a);

/* b <- A^{-1} b with the factor of impactgen_cholesky_factor (forward and back substitution). */
IMPACTGEN_RT void impactgen_cholesky_subst(int n, const double *a, double *b);

#endif /* IMPACTGEN_LINSOLVE_H */
