/*
 * impactgen's C runtime: the numerically integrated flow to the first time an event function
 * reaches 0 from below (the generated contact modes NAME_GUARD_contact: the constrained flow until
 * the contact force lambda vanishes), on DOP853 with SciPy's step control, as the guard flights.
 */
#ifndef IMPACTGEN_EVENT_FLIGHT_H
#define IMPACTGEN_EVENT_FLIGHT_H

#include "impactgen_bracket.h"
#include "impactgen_dop853.h"
#include "impactgen_rt.h"
#include "impactgen_runtime.h"

/* An event function of the flow (a contact's: -lambda) at z. */
typedef double (*impactgen_event_fn)(const double *z, const double *u, const double *p);

/* The doubles of work that impactgen_event_fly needs for a flow of dim states. */
#define IMPACTGEN_EVENT_FLY_WORK(dim) (28 * (dim) + IMPACTGEN_RK_SAMPLES + 1)

/* The flow z' = f(z) of dim states from z0 (ev(z0) < 0, checked by the caller) to the first time
 * ev reaches 0 from below: ev sampled on the dense output at IMPACTGEN_RK_SAMPLES - 1 interior
 * points and at both ends of every step, the earliest sign change confirmed and refined on single
 * steps by the Illinois variant of regula falsi with a bisection every fourth iteration (the
 * guard flights' rule) to a bracket of 2 DBL_EPSILON (t + hi). work: IMPACTGEN_EVENT_FLY_WORK(dim)
 * doubles. Returns IMPACTGEN_OK (the time and the state there, dim values), IMPACTGEN_NO_IMPACT
 * at o->t_max, IMPACTGEN_STEP_LIMIT, IMPACTGEN_STEP_UNDERFLOW, or IMPACTGEN_DOMAIN (a non-finite
 * flow or event). */
IMPACTGEN_RT int impactgen_event_fly(int dim, impactgen_rhs_fn f, impactgen_event_fn ev, const double *z0,
                                     const double *u, const double *p, const impactgen_flight_options *o, double *work,
                                     double *t_hit, double *z_out);

#endif /* IMPACTGEN_EVENT_FLIGHT_H */
