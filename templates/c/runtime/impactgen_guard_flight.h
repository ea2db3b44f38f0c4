/*
 * impactgen's C runtime: the numerically integrated flight to the first guard reached (the
 * generated NAME_flight of a non-polynomial flow, and the flights of NAME_impact and
 * NAME_impact_jac), on DOP853 with SciPy's step control.
 *
 * The model describes its system once (impactgen_guard_system: the right-hand side, the guards,
 * their normal rates and conditions, and the sizes); the rules of derive/tolerances.py decide a
 * start on or beyond a guard, grazing, persistent contact and simultaneous impacts, as in the
 * closed-form flights.
 */
#ifndef IMPACTGEN_GUARD_FLIGHT_H
#define IMPACTGEN_GUARD_FLIGHT_H

#include "impactgen_bracket.h"
#include "impactgen_dop853.h"
#include "impactgen_rt.h"
#include "impactgen_runtime.h"

/* Every guard's value (h_g, its normal rate dh_g/dt along the flow, or its condition) at z. */
typedef void (*impactgen_guard_fn)(const double *z, const double *u, const double *p, double *out);

typedef struct impactgen_guard_system {
    int dim;                   /* states integrated: z = (q, q_dot[, t]), then any variational states */
    int n;                     /* coordinates q = z[0 .. n): the guard tolerance's scale 1 + max|q_i| */
    int nz;                    /* z[0 .. nz) = (q, q_dot[, t]): what the guards read */
    int n_guards;
    impactgen_rhs_fn rhs;      /* z' = f(z) on all dim states */
    impactgen_guard_fn guards; /* h_g(z) for every guard */
    impactgen_guard_fn rates;  /* the normal rates of every guard at z */
    impactgen_guard_fn when;   /* the guards' conditions (a crossing is an impact only where > 0), or NULL: none */
} impactgen_guard_system;

/* The doubles of work that impactgen_guard_fly needs for a system of dim states and n_guards guards. */
#define IMPACTGEN_GUARD_FLY_WORK(dim, n_guards) (28 * (dim) + (IMPACTGEN_RK_SAMPLES + 9) * (n_guards))

/* The flight of sys from z0 (finite, checked by the caller) to the first guard reached, with the
 * options o (checked) and the tolerances tol = (GUARD_TOL, GRAZING_TOL) of NAME_tolerances; work:
 * IMPACTGEN_GUARD_FLY_WORK(sys->dim, sys->n_guards) doubles. Returns IMPACTGEN_OK with the time,
 * the state there (z_hit, sys->dim values) and the guard; or IMPACTGEN_DOMAIN (a start beyond a
 * guard or moving into one, a flow or guard not finite), IMPACTGEN_GRAZING, IMPACTGEN_CONTACT,
 * IMPACTGEN_SIMULTANEOUS, IMPACTGEN_NO_IMPACT (none by o->t_max), IMPACTGEN_STEP_LIMIT or
 * IMPACTGEN_STEP_UNDERFLOW. */
IMPACTGEN_RT int impactgen_guard_fly(const impactgen_guard_system *sys, const double *tol, const double *z0,
                                     const double *u, const double *p, const impactgen_flight_options *o, double *work,
                                     double *t_hit, double *z_hit, int *guard);

#endif /* IMPACTGEN_GUARD_FLIGHT_H */
