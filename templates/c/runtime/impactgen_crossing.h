/*
 * impactgen's C runtime: the first contact of a closed-form flight with a guard whose value along
 * the flight is a quadratic c0 + c1 t + c2 t^2 (derive/poincare.py first_crossing, with the rules
 * of derive/tolerances.py).
 */
#ifndef IMPACTGEN_CROSSING_H
#define IMPACTGEN_CROSSING_H

#include "impactgen_rt.h"

/* First contact t >= 0 of c0 + c1 t + c2 t^2 = 0 from below: returns 1 with the time *t and the
 * normal rate *rate there, or 0 if there is none. on_guard: the start is on this guard (the caller
 * passes c0 = 0); tol_r: the grazing threshold GRAZING_TOL * S of these coefficients
 * (impactgen_rate_scale). On the guard, a state that does not clearly leave (c1 > -tol_r) is a
 * contact at t = 0 (the caller has already returned DOMAIN for c1 > tol_r, a state moving into
 * the guard); a leaving one returns at -c1 / c2. Off the guard, a near miss within tol_r of a
 * double root (D < 0) is a touch at -c1 / (2 c2), rate 0. */
IMPACTGEN_RT int impactgen_first_crossing(double c0, double c1, double c2, int on_guard, double tol_r, double *t,
                                          double *rate);

/* The rate scale S = 1 + |c1| + 2 sqrt|c0 c2| of the grazing test (derive/tolerances.py rate_scale). */
IMPACTGEN_RT double impactgen_rate_scale(double c0, double c1, double c2);

#endif /* IMPACTGEN_CROSSING_H */
