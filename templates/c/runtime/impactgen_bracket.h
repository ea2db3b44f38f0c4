/*
 * impactgen's C runtime: the refinement of a sign change of an event along one integration step,
 * shared by the guard flights (impactgen_guard_flight.c) and the contact phases
 * (impactgen_event_flight.c).
 */
#ifndef IMPACTGEN_BRACKET_H
#define IMPACTGEN_BRACKET_H

#include "impactgen_rt.h"

/* The value at tau (time since the step's start) of the function whose root is sought; ctx is
 * the caller's state. */
typedef double (*impactgen_value_fn)(void *ctx, double tau);

/* The upward crossing in [lo, hi] (value(lo) = glo < 0 <= ghi = value(hi)), refined by the
 * Illinois variant of regula falsi with a bisection every fourth iteration, to a bracket of
 * 2 DBL_EPSILON (t0 + hi) (t0: the step's start time) or 200 iterations. Returns the end of the
 * final bracket (where the value is >= 0), or -1 if a value was not finite. */
IMPACTGEN_RT double impactgen_refine_crossing(impactgen_value_fn value, void *ctx, double t0, double lo, double glo,
                                              double hi, double ghi);

#endif /* IMPACTGEN_BRACKET_H */
