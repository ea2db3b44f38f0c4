/*
 * impactgen's C runtime: DOP853 (Dormand & Prince; Hairer, Norsett & Wanner, Solving Ordinary
 * Differential Equations I, sec. II.10), order 8 with error estimators of orders 5 and 3 and a
 * dense output of order 7. The coefficients are those of scipy.integrate.DOP853
 * (tests/runtime/test_c_runtime.py checks them digit for digit); the step control, the error norm and the
 * first step follow SciPy's DOP853 and select_initial_step line by line, so that the two agree
 * step for step up to rounding. The flows are autonomous (a model that reads the time carries it
 * as a state): the nodes c_i of the tableau are not needed.
 *
 * The work arrays of a system of dim states: k, 16 rows of dim (row 0 holds f(z) on entry of a
 * step, rows 1 .. 12 the stages, rows 13 .. 15 the dense output's extra stages), F, 7 rows of dim
 * (the dense output of one step), and w, dim doubles of scratch.
 */
#ifndef IMPACTGEN_DOP853_H
#define IMPACTGEN_DOP853_H

#include "impactgen_rt.h"
#include "impactgen_runtime.h"

/* Guard samples per step: the dense output is evaluated at IMPACTGEN_RK_SAMPLES - 1 interior
 * points as well as at both ends (derive/specs.py RK_SAMPLES). */
#define IMPACTGEN_RK_SAMPLES 4
/* The step that tells persistent contact from grazing at a tangent start (derive/specs.py RK_PROBE). */
#define IMPACTGEN_RK_PROBE 1e-3

/* The right-hand side z' = f(z; u, p): u the controls held over the flight (read where actuator
 * inputs appear in the forces), p the parameters. */
typedef void (*impactgen_rhs_fn)(const double *z, const double *u, const double *p, double *dz);

/* The options in force: *opt, or the defaults for NULL; 0 if an option is out of range. */
IMPACTGEN_RT int impactgen_flight_options_get(const impactgen_flight_options *opt, impactgen_flight_options *o);

/* One DOP853 step of length h from z. On entry k[0 .. dim) holds f(z); on return rows 1 .. 11 of
 * k hold the stages and row 12 holds f(znew). Returns SciPy's DOP853 error norm (accept the step
 * iff it is < 1), INFINITY if znew or the norm is not finite. */
IMPACTGEN_RT double impactgen_dop853_step(int dim, impactgen_rhs_fn f, const double *u, const double *p, const double *z,
                                          double h, double rtol, double atol, double *k, double *w, double *znew);

/* The dense output of an accepted step z -> znew of length h (k as left by impactgen_dop853_step):
 * the three extra stages into rows 13 .. 15 of k, then F. */
IMPACTGEN_RT void impactgen_dop853_dense(int dim, impactgen_rhs_fn f, const double *u, const double *p, const double *z,
                                         const double *znew, double h, double *k, double *w, double *F);

/* The first m states of the dense output at the fraction x in [0, 1] of the step (SciPy's
 * Dop853DenseOutput; F has rows of dim). */
IMPACTGEN_RT void impactgen_dop853_eval(int m, int dim, const double *z, const double *F, double x, double *out);

/* SciPy's select_initial_step for an error estimator of order 7 (f0 = f(z); f1: dim doubles of scratch). */
IMPACTGEN_RT double impactgen_dop853_first_step(int dim, impactgen_rhs_fn f, const double *u, const double *p,
                                                const double *z, const double *f0, double t_max, double rtol,
                                                double atol, double *w, double *f1);

#endif /* IMPACTGEN_DOP853_H */
