/* Hand-written reference: the bouncing disk's return map to the table (paper 1, §V-VI): lift the
 * section state with u_prev, fly ballistically with u held, and apply the constrained reset
 * (eqs. 9-10) with (u, ud), written directly from the closed forms. Same ABI as
 * bouncing_disk_table_poincare. Not generated; used by benchmarks/codegen_bench.py. */
#include <math.h>

int handwritten_disk_reset(const double *q, const double *v, const double *u, const double *ud,
                           const double *p, double *out);

int handwritten_disk_poincare(const double *x, const double *u_prev, const double *u, const double *ud,
                              const double *p, double *x_next)
{
    const double r = p[1], g = p[3];
    const double y0 = (r + x[0] * sin(u_prev[0]) + u_prev[1]) / cos(u_prev[0]);   /* on the table */
    const double s = sin(u[0]), c = cos(u[0]);
    /* h(t) = s x(t) - c y(t) + r + v = c0 + c1 t + c2 t^2 along the parabola */
    const double c0 = s * x[0] - c * y0 + r + u[1];
    const double c1 = s * x[2] - c * x[3];
    const double c2 = 0.5 * g * c;
    double t, q[3], v[3];
    int st;
    if (!(c2 > 0.0) || c0 > 0.0) {
        return 2;
    }
    if (c0 == 0.0) {
        if (!(c1 < 0.0)) {
            return 2;
        }
        t = -c1 / c2;                                      /* leaves the table, returns to it */
    } else {
        t = (-c1 + sqrt(c1 * c1 - 4.0 * c0 * c2)) / (2.0 * c2);   /* the positive root */
    }
    q[0] = x[0] + x[2] * t;
    q[1] = y0 + x[3] * t - 0.5 * g * t * t;
    q[2] = x[1] + x[4] * t;
    v[0] = x[2];
    v[1] = x[3] - g * t;
    v[2] = x[4];
    st = handwritten_disk_reset(q, v, u, ud, p, v);
    if (st != 0) {
        return st;
    }
    x_next[0] = q[0];
    x_next[1] = q[2];
    x_next[2] = v[0];
    x_next[3] = v[1];
    x_next[4] = v[2];
    return 0;
}
