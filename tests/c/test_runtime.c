/*
 * The C runtime's own test driver (issue 30 section 3): templates/c/runtime compiled as plain C99,
 * without any generated model, against answers known in closed form.
 *
 *   - impactgen_flight_options_get: defaults and every out-of-range option;
 *   - impactgen_cholesky_factor / _subst: a 3 x 3 SPD system with an integer solution, and the
 *     refusal of a singular, an indefinite and a non-finite matrix;
 *   - impactgen_refine_crossing: the root 1/2 of tau^2 - 1/4 and of cos(pi tau) (reversed sign), a
 *     non-finite value;
 *   - impactgen_first_crossing / impactgen_poly_crossing: roots of quadratics and of a cubic with
 *     known roots, a near miss (touch) and a polynomial that never reaches zero;
 *   - DOP853 (impactgen_dop853_step, _dense, _eval, _first_step): the harmonic oscillator over one
 *     period with SciPy's step control, against (cos t, -sin t), and the dense output inside a step;
 *   - impactgen_guard_fly: a falling ball to the floor (t = sqrt(2 y0 / g), v = -sqrt(2 g y0)), the
 *     harmonic oscillator to the level 1/2 (t = pi / 6), NO_IMPACT by t_max, DOMAIN for a start
 *     beyond the guard, STEP_LIMIT after max_steps;
 *   - impactgen_event_fly: the oscillator to the event z0 = 1/2.
 *
 * tests/runtime/test_c_runtime.py compiles it with -std=c99 -Wall -Wextra -Werror and runs it; the exit
 * status is the number of failed checks, and each failure prints one line.
 */
#include <float.h>
#include <math.h>
#include <stdio.h>

#include "impactgen_bracket.h"
#include "impactgen_dop853.h"
#include "impactgen_event_flight.h"
#include "impactgen_guard_flight.h"
#include "impactgen_linsolve.h"
#include "impactgen_polyroots.h"

#ifndef M_PI
#define M_PI 3.14159265358979323846
#endif

static int failures = 0;
static int checks = 0;

static void check(int ok, const char *what, double got, double want)
{
    ++checks;
    if (!ok) {
        ++failures;
        printf("FAIL %s: got %.17g, want %.17g\n", what, got, want);
    }
}

static void close_to(const char *what, double got, double want, double tol)
{
    check(fabs(got - want) <= tol * (1.0 + fabs(want)), what, got, want);
}

/* ---- the flows */
static const double G = 9.81;

static void ball_rhs(const double *z, const double *u, const double *p, double *dz)
{
    (void)u;
    (void)p;
    dz[0] = z[1];
    dz[1] = -G;
}

static void ball_guard(const double *z, const double *u, const double *p, double *out)
{
    (void)u;
    (void)p;
    out[0] = -z[0]; /* free while y > 0: h = -y < 0 */
}

static void ball_rate(const double *z, const double *u, const double *p, double *out)
{
    (void)u;
    (void)p;
    out[0] = -z[1];
}

static void osc_rhs(const double *z, const double *u, const double *p, double *dz)
{
    (void)u;
    dz[0] = z[1];
    dz[1] = -p[0] * p[0] * z[0];
}

static void osc_guard(const double *z, const double *u, const double *p, double *out)
{
    (void)u;
    (void)p;
    out[0] = z[0] - 0.5;
}

static void osc_rate(const double *z, const double *u, const double *p, double *out)
{
    (void)u;
    (void)p;
    out[0] = z[1];
}

static double osc_event(const double *z, const double *u, const double *p)
{
    (void)u;
    (void)p;
    return z[0] - 0.5;
}

static void test_options(void)
{
    impactgen_flight_options o, bad;
    const impactgen_flight_options defaults = IMPACTGEN_FLIGHT_OPTIONS_DEFAULT;
    check(impactgen_flight_options_get(NULL, &o) == 1, "defaults accepted", 0, 1);
    close_to("default rtol", o.rtol, 1e-12, 0);
    close_to("default t_max", o.t_max, 100.0, 0);
    check(o.max_steps == 1000000L, "default max_steps", (double)o.max_steps, 1e6);
    bad = defaults;
    bad.rtol = 1e-17;
    check(!impactgen_flight_options_get(&bad, &o), "rtol below 100 eps refused", bad.rtol, 0);
    bad = defaults;
    bad.rtol = 1.0;
    check(!impactgen_flight_options_get(&bad, &o), "rtol 1 refused", bad.rtol, 0);
    bad = defaults;
    bad.atol = -1.0;
    check(!impactgen_flight_options_get(&bad, &o), "negative atol refused", bad.atol, 0);
    bad = defaults;
    bad.t_max = 0.0;
    check(!impactgen_flight_options_get(&bad, &o), "t_max 0 refused", bad.t_max, 0);
    bad = defaults;
    bad.t_max = INFINITY;
    check(!impactgen_flight_options_get(&bad, &o), "infinite t_max refused", bad.t_max, 0);
    bad = defaults;
    bad.max_steps = 0;
    check(!impactgen_flight_options_get(&bad, &o), "max_steps 0 refused", 0, 0);
    bad = defaults;
    bad.h0 = NAN;
    check(!impactgen_flight_options_get(&bad, &o), "NaN h0 refused", bad.h0, 0);
    bad = defaults;
    bad.h_max = -1.0;
    check(!impactgen_flight_options_get(&bad, &o), "negative h_max refused", bad.h_max, 0);
}

static void test_cholesky(void)
{
    /* A = L L^T with L = [[2,0,0],[1,3,0],[-1,2,1]]; x = (1, -2, 3), b = A x. */
    double a[9] = {4, 2, -2, 2, 10, 5, -2, 5, 6};
    double x[3] = {1, -2, 3};
    double b[3];
    double sing[4] = {1, 2, 2, 4};
    double indef[4] = {1, 2, 2, 1};
    double nonfinite[4] = {1, 0, 0, NAN};
    int i, j;
    for (i = 0; i < 3; ++i) {
        b[i] = 0;
        for (j = 0; j < 3; ++j) {
            b[i] += a[3 * i + j] * x[j];
        }
    }
    check(impactgen_cholesky_factor(3, a) == 1, "SPD matrix factored", 0, 1);
    impactgen_cholesky_subst(3, a, b);
    close_to("cholesky x0", b[0], 1.0, 1e-15);
    close_to("cholesky x1", b[1], -2.0, 1e-15);
    close_to("cholesky x2", b[2], 3.0, 1e-15);
    check(impactgen_cholesky_factor(2, sing) == 0, "singular matrix refused", 0, 0);
    check(impactgen_cholesky_factor(2, indef) == 0, "indefinite matrix refused", 0, 0);
    check(impactgen_cholesky_factor(2, nonfinite) == 0, "non-finite matrix refused", 0, 0);
}

static void test_crossings(void)
{
    double t, rate, tol;
    /* -1 + t^2: crossing at t = 1 with rate 2 */
    check(impactgen_first_crossing(-1.0, 0.0, 1.0, 0, 1e-7, &t, &rate) == 1, "quadratic crossing found", 0, 1);
    close_to("quadratic t", t, 1.0, 1e-15);
    close_to("quadratic rate", rate, 2.0, 1e-15);
    /* -1 + 2 t: linear, t = 1/2 */
    check(impactgen_first_crossing(-1.0, 2.0, 0.0, 0, 1e-7, &t, &rate) == 1, "linear crossing found", 0, 1);
    close_to("linear t", t, 0.5, 1e-15);
    /* -1 - t^2 never reaches 0 */
    check(impactgen_first_crossing(-1.0, 0.0, -1.0, 0, 1e-7, &t, &rate) == 0, "receding quadratic: none", t, 0);
    /* on the guard, leaving (c1 < 0) and pulled back (c2 > 0): returns at -c1 / c2 */
    check(impactgen_first_crossing(0.0, -2.0, 1.0, 1, 1e-7, &t, &rate) == 1, "return to the guard", 0, 1);
    close_to("return t", t, 2.0, 1e-15);
    close_to("return rate", rate, 2.0, 1e-15);
    /* rate scale 1 + |c1| + 2 sqrt|c0 c2| */
    close_to("rate scale", impactgen_rate_scale(-4.0, 3.0, 1.0), 8.0, 1e-15);
    {
        /* (t - 1)(t - 2)(t - 3) = -6 + 11 t - 6 t^2 + t^3: first contact t = 1, rate p'(1) = 2 */
        const double c[4] = {-6.0, 11.0, -6.0, 1.0};
        check(impactgen_poly_crossing(3, c, 0, 1e-7, &t, &rate, &tol) == 1, "cubic crossing found", 0, 1);
        close_to("cubic t", t, 1.0, 1e-13);
        close_to("cubic rate", rate, 2.0, 1e-12);
    }
    {
        /* -(t - 2)^2 (t^2 + 1) touches 0 at t = 2 from below: a touch, whose rate the caller reads as grazing */
        const double c[5] = {-4.0, 4.0, -5.0, 4.0, -1.0};
        check(impactgen_poly_crossing(4, c, 0, 1e-7, &t, &rate, &tol) == 1, "quartic touch found", 0, 1);
        close_to("quartic touch t", t, 2.0, 1e-6);
        check(fabs(rate) <= tol, "quartic touch: rate within the grazing tolerance (GRAZING)", rate, tol);
    }
    {
        /* -1 - t^4 never reaches 0 */
        const double c[5] = {-1.0, 0.0, 0.0, 0.0, -1.0};
        check(impactgen_poly_crossing(4, c, 0, 1e-7, &t, &rate, &tol) == 0, "receding quartic: none", t, 0);
    }
}

static double square_minus_quarter(void *ctx, double tau)
{
    ++*(int *)ctx;
    return tau * tau - 0.25;
}

static double minus_cos(void *ctx, double tau)
{
    ++*(int *)ctx;
    return -cos(M_PI * tau);
}

static double nan_after_first(void *ctx, double tau)
{
    (void)tau;
    return ++*(int *)ctx > 1 ? NAN : -1.0;
}

static void test_refine(void)
{
    int calls = 0;
    double r = impactgen_refine_crossing(square_minus_quarter, &calls, 0.0, 0.0, -0.25, 1.0, 0.75);
    close_to("refine tau^2 - 1/4", r, 0.5, 4.0 * DBL_EPSILON);
    check(calls > 0 && calls < 200, "refine: fewer than 200 evaluations", calls, 200);
    calls = 0;
    r = impactgen_refine_crossing(minus_cos, &calls, 10.0, 0.0, -1.0, 1.0, 1.0);
    close_to("refine -cos(pi tau)", r, 0.5, 40.0 * DBL_EPSILON);
    check(-cos(M_PI * r) >= 0.0, "refine returns the bracket's upper end", -cos(M_PI * r), 0);
    calls = 0;
    r = impactgen_refine_crossing(nan_after_first, &calls, 0.0, 0.0, -1.0, 1.0, 1.0);
    check(r == -1.0, "refine: a non-finite value gives -1", r, -1.0);
}

static void test_dop853(void)
{
    /* z' = (z1, -z0) from (1, 0) over one period, with SciPy's step control; then the dense output
     * in the middle of the last step against the exact solution. */
    const double p[1] = {1.0};
    double z[2] = {1.0, 0.0}, zn[2], k[16 * 2], w[2], F[7 * 2], f1[2], mid[2];
    double t = 0.0, h, err, tend = 2.0 * M_PI, last_t = 0.0, last_h = 0.0, last_z[2] = {0, 0};
    double last_F[7 * 2];
    int steps = 0, i;
    osc_rhs(z, NULL, p, k);
    h = impactgen_dop853_first_step(2, osc_rhs, NULL, p, z, k, tend, 1e-12, 1e-12, w, f1);
    check(h > 0 && h < tend, "first step in (0, t_end)", h, 0);
    while (t < tend && steps < 10000) {
        if (t + h > tend) {
            h = tend - t;
        }
        err = impactgen_dop853_step(2, osc_rhs, NULL, p, z, h, 1e-12, 1e-12, k, w, zn);
        if (err < 1.0) {
            impactgen_dop853_dense(2, osc_rhs, NULL, p, z, zn, h, k, w, F);
            last_t = t;
            last_h = h;
            last_z[0] = z[0];
            last_z[1] = z[1];
            for (i = 0; i < 14; ++i) {
                last_F[i] = F[i];
            }
            t += h;
            z[0] = zn[0];
            z[1] = zn[1];
            for (i = 0; i < 2; ++i) {
                k[i] = k[12 * 2 + i]; /* FSAL: f(znew) */
            }
            h *= fmin(10.0, fmax(0.2, 0.9 * pow(err > 0 ? err : 1e-300, -1.0 / 8.0)));
        } else {
            h *= fmax(0.2, 0.9 * pow(err, -1.0 / 8.0));
            osc_rhs(z, NULL, p, k);
        }
        ++steps;
    }
    check(steps < 10000, "oscillator period in fewer than 10000 steps", steps, 0);
    close_to("dop853 z0(2 pi)", z[0], 1.0, 1e-10);
    close_to("dop853 z1(2 pi)", z[1], 0.0, 1e-10);
    impactgen_dop853_eval(2, 2, last_z, last_F, 0.5, mid);
    close_to("dense output z0", mid[0], cos(last_t + 0.5 * last_h), 1e-10);
    close_to("dense output z1", mid[1], -sin(last_t + 0.5 * last_h), 1e-10);
}

static void test_guard_fly(void)
{
    const double tol[2] = {9.313225746154785e-10, 1.1920928955078125e-07}; /* 2^-30, 2^-23 */
    const double p[1] = {1.0};
    double work[IMPACTGEN_GUARD_FLY_WORK(2, 1)];
    double t_hit, z_hit[2];
    int guard = -1, st;
    impactgen_guard_system ball = {2, 1, 2, 1, ball_rhs, ball_guard, ball_rate, NULL};
    impactgen_guard_system osc = {2, 1, 2, 1, osc_rhs, osc_guard, osc_rate, NULL};
    impactgen_flight_options o = IMPACTGEN_FLIGHT_OPTIONS_DEFAULT;
    const impactgen_flight_options d = IMPACTGEN_FLIGHT_OPTIONS_DEFAULT; /* the flights take checked options */
    {
        const double z0[2] = {2.0, 0.0};
        st = impactgen_guard_fly(&ball, tol, z0, NULL, p, &d, work, &t_hit, z_hit, &guard);
        check(st == IMPACTGEN_OK, "ball reaches the floor", st, IMPACTGEN_OK);
        close_to("ball impact time", t_hit, sqrt(2.0 * 2.0 / G), 1e-12);
        close_to("ball impact velocity", z_hit[1], -sqrt(2.0 * G * 2.0), 1e-11);
        check(guard == 0, "ball guard index", guard, 0);
    }
    {
        const double z0[2] = {0.0, 1.0};
        st = impactgen_guard_fly(&osc, tol, z0, NULL, p, &d, work, &t_hit, z_hit, &guard);
        check(st == IMPACTGEN_OK, "oscillator reaches 1/2", st, IMPACTGEN_OK);
        close_to("oscillator hit time", t_hit, M_PI / 6.0, 1e-12);
        close_to("oscillator hit velocity", z_hit[1], cos(M_PI / 6.0), 1e-11);
    }
    {
        const double z0[2] = {0.0, 0.1}; /* amplitude 0.1: never reaches 1/2 */
        o.t_max = 20.0;
        st = impactgen_guard_fly(&osc, tol, z0, NULL, p, &o, work, &t_hit, z_hit, &guard);
        check(st == IMPACTGEN_NO_IMPACT, "small oscillation: no impact by t_max", st, IMPACTGEN_NO_IMPACT);
    }
    {
        const double z0[2] = {0.7, 0.0}; /* beyond the guard */
        st = impactgen_guard_fly(&osc, tol, z0, NULL, p, &d, work, &t_hit, z_hit, &guard);
        check(st == IMPACTGEN_DOMAIN, "start beyond the guard: DOMAIN", st, IMPACTGEN_DOMAIN);
    }
    {
        const double z0[2] = {0.0, 1.0};
        o = d;
        o.max_steps = 2; /* pi / 6 takes more than two steps at rtol 1e-12 */
        st = impactgen_guard_fly(&osc, tol, z0, NULL, p, &o, work, &t_hit, z_hit, &guard);
        check(st == IMPACTGEN_STEP_LIMIT, "two steps: the step limit", st, IMPACTGEN_STEP_LIMIT);
    }
}

static void test_event_fly(void)
{
    const double q[1] = {1.0}; /* unit frequency: z0 = sin t reaches 1/2 at pi / 6 */
    double work[IMPACTGEN_EVENT_FLY_WORK(2)];
    double t_hit, z_out[2];
    const double z0[2] = {0.0, 1.0};
    int st;
    impactgen_flight_options o = IMPACTGEN_FLIGHT_OPTIONS_DEFAULT;
    st = impactgen_event_fly(2, osc_rhs, osc_event, z0, NULL, q, &o, work, &t_hit, z_out);
    check(st == IMPACTGEN_OK, "event z0 = 1/2 found", st, IMPACTGEN_OK);
    close_to("event time", t_hit, M_PI / 6.0, 1e-12);
    close_to("event state", z_out[0], 0.5, 1e-12);
    o.t_max = 0.1;
    st = impactgen_event_fly(2, osc_rhs, osc_event, z0, NULL, q, &o, work, &t_hit, z_out);
    check(st == IMPACTGEN_NO_IMPACT, "event after t_max: NO_IMPACT", st, IMPACTGEN_NO_IMPACT);
}

int main(void)
{
    test_options();
    test_cholesky();
    test_crossings();
    test_refine();
    test_dop853();
    test_guard_fly();
    test_event_fly();
    printf("%d checks, %d failed\n", checks, failures);
    return failures > 0 || checks == 0 ? 1 : 0;
}
