/* Hand-written reference: the bouncing disk's constrained table reset (paper 1, eqs. 9-10)
 * for general u, u_dot, v_dot, written directly from the closed form in derive/impact.py.
 * Same ABI as bouncing_disk_table_reset. Not generated; used by benchmarks/codegen_bench.py. */
#include <math.h>

int handwritten_disk_reset(const double *q, const double *v, const double *u, const double *ud,
                           const double *p, double *out)
{
    const double m = p[0], r = p[1], inertia = p[2];
    const double s = sin(u[0]), c = cos(u[0]);
    const double b = ud[0] * (q[0] * c + q[1] * s) + ud[1];   /* h_u . u_dot */
    const double sigma = s * v[0] - c * v[1] + b;             /* approach rate */
    double w, gram, lam, eps, o0, o1, o2;
    if (!(sigma > 0.0)) {
        return 1;
    }
    w = c * v[0] + s * v[1] + r * v[2];                       /* eta(q_dot^-) */
    gram = 1.0 / m + r * r / inertia;                         /* eta M^-1 eta^T */
    lam = -w / gram;
    /* gamma = dh M^-1 dh^T = 1/m; eps = -(sigma + sqrt(sigma^2 + gamma Q)) / gamma, Q = w^2/G */
    eps = -m * (sigma + sqrt(sigma * sigma + w * w / (m * gram)));
    o0 = v[0] + (lam * c + eps * s) / m;
    o1 = v[1] + (lam * s - eps * c) / m;
    o2 = v[2] + lam * r / inertia;
    if (!isfinite(o0) || !isfinite(o1) || !isfinite(o2)) {
        return 2;
    }
    out[0] = o0;
    out[1] = o1;
    out[2] = o2;
    return 0;
}
