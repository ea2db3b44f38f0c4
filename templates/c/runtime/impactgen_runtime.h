/*
 * impactgen's C runtime: the public part, shared by every generated model.
 *
 * The status codes every generated function returns and the options of the numerically
 * integrated flights. impactgen pastes this file verbatim into each generated NAME.h (so that a
 * model's header and source stay a self-contained pair); the include guard lets a driver include
 * the headers of several models. The values mirror impactgen/runtime/codegen.py's STATUS and
 * derive/specs.py's RK_* constants (tests/runtime/test_c_runtime.py checks that they agree).
 */
#ifndef IMPACTGEN_RUNTIME_H
#define IMPACTGEN_RUNTIME_H

#define IMPACTGEN_OK 0
#define IMPACTGEN_NO_IMPACT 1       /* reset: not approaching the guard; flight: guard never reached */
#define IMPACTGEN_DOMAIN 2          /* non-finite input, or a result outside the formula's domain */
#define IMPACTGEN_GRAZING 3         /* flight: tangential contact (double root or tiny dh(qd) at the contact) */
#define IMPACTGEN_OTHER_GUARD 4     /* Poincare map: another guard is reached first */
#define IMPACTGEN_CONTACT 5         /* flight: a start on a guard, tangent to it and accelerated into it (persistent contact, not a flight) */
#define IMPACTGEN_SIMULTANEOUS 6    /* flight, Poincare map: two or more guards reached at the same instant */
#define IMPACTGEN_STEP_LIMIT 7      /* numerical flight: opt->max_steps steps (accepted and rejected) taken without an impact */
#define IMPACTGEN_STEP_UNDERFLOW 8  /* numerical flight: the step size fell below 10 ulp of the time (stiff or singular flow) */
#define IMPACTGEN_BAD_OPTIONS 9     /* numerical flight: an option out of range (see impactgen_flight_options) */
#define IMPACTGEN_NO_LIFTOFF 10     /* contact: the guard still holds the state at opt->t_max */
#define IMPACTGEN_NOT_IN_CONTACT 11 /* contact: lambda <= 0 at the start (the state lifts off at once) */

/* Options of the numerically integrated flights (DOP853 with dense output; pass NULL for the
 * defaults). The local error of every step is kept below atol + rtol |z_i| in SciPy's DOP853
 * norm; rtol must be in [100 DBL_EPSILON, 1), atol >= 0, t_max > 0, max_steps >= 1, h0 >= 0, h_max >= 0
 * (all finite), else IMPACTGEN_BAD_OPTIONS. */
typedef struct impactgen_flight_options {
    double rtol;    /* relative tolerance (default 1e-12) */
    double atol;    /* absolute tolerance (default 1e-12) */
    double t_max;   /* horizon: IMPACTGEN_NO_IMPACT if no guard is reached by then (default 100.0) */
    long max_steps; /* steps, accepted and rejected, before IMPACTGEN_STEP_LIMIT (default 1000000) */
    double h0;      /* first step; 0 chooses it as SciPy does (default 0) */
    double h_max;   /* largest step; 0 for no limit (default 0). Guards are sampled at 3 interior points
                     * of every step besides its ends: a guard entered and left within a quarter step is
                     * not seen, so bound the step by a quarter of the shortest such passage. */
} impactgen_flight_options;
#define IMPACTGEN_FLIGHT_OPTIONS_DEFAULT { 1e-12, 1e-12, 100.0, 1000000L, 0.0, 0.0 }

#endif /* IMPACTGEN_RUNTIME_H */
