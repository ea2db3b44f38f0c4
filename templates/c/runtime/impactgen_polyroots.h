/*
 * impactgen's C runtime: the first contact of a closed-form flight with a guard whose value along
 * the flight is a polynomial of degree >= 3 in t (a curved guard under gravity). Exact root
 * isolation, line by line the algorithm of derive/polyroots.py: Fujiwara bound, derivative
 * cascade, safeguarded Newton, touches as GRAZING.
 */
#ifndef IMPACTGEN_POLYROOTS_H
#define IMPACTGEN_POLYROOTS_H

#include "impactgen_crossing.h"
#include "impactgen_rt.h"

/* derive/polyroots.py's MAX_POLY_DEGREE and MAX_ITERATIONS. */
#define IMPACTGEN_MAX_POLY_DEGREE 16
#define IMPACTGEN_POLY_ITERATIONS 400

/* First contact t >= 0 of sum_k c_in[k] t^k = 0 (deg <= IMPACTGEN_MAX_POLY_DEGREE) from below
 * (derive/polyroots.py poly_first_contact): returns 1 with the time, the rate p'(t) (0 for a
 * touch) and its grazing tolerance gtol S(t), or 0. on_guard: the start is on the guard (c0 is
 * taken as 0). Below degree 3 it is impactgen_first_crossing. */
IMPACTGEN_RT int impactgen_poly_crossing(int deg, const double *c_in, int on_guard, double gtol, double *t, double *rate,
                                         double *tol);

#endif /* IMPACTGEN_POLYROOTS_H */
