/* impactgen's C runtime: polynomial root isolation (impactgen_polyroots.h). */
#include <float.h>
#include <math.h>

#include "impactgen_polyroots.h"

static double impactgen_horner(int d, const double *c, double t)
{
    double v = 0.0;
    int k;
    for (k = d; k >= 0; --k) {
        v = v * t + c[k];
    }
    return v;
}

static void impactgen_derivative(int d, const double *c, double *dc)
{
    int k;
    for (k = 1; k <= d; ++k) {
        dc[k - 1] = k * c[k];
    }
}

static double impactgen_fujiwara_bound(int d, const double *c)
{
    const double lead = fabs(c[d]);
    double best = 0.0;
    int k;
    for (k = 1; k <= d; ++k) {
        double ratio = fabs(c[d - k]) / lead;
        if (k == d) {
            ratio /= 2.0;
        }
        if (ratio > 0.0) {
            const double r = pow(ratio, 1.0 / k);
            if (r > best) {
                best = r;
            }
        }
    }
    return 2.0 * best;
}

/* The root of c on [lo, hi], where c changes sign and is monotone (derive/polyroots.py refine). */
static double impactgen_refine(int d, const double *c, const double *dc, double lo, double hi)
{
    double flo = impactgen_horner(d, c, lo);
    double x, width;
    int it;
    if (flo == 0.0) {
        return lo;
    }
    x = 0.5 * (lo + hi);
    width = hi - lo;
    for (it = 0; it < IMPACTGEN_POLY_ITERATIONS; ++it) {
        const double fx = impactgen_horner(d, c, x);
        double dfx;
        int step_ok = 0;
        if (fx == 0.0) {
            return x;
        }
        if ((fx < 0.0) == (flo < 0.0)) {
            lo = x;
            flo = fx;
        } else {
            hi = x;
        }
        if (hi - lo <= 4.0 * DBL_EPSILON * fmax(fabs(lo), fabs(hi)) || hi - lo <= 1e-300) {
            break;
        }
        dfx = impactgen_horner(d - 1, dc, x);
        if (dfx != 0.0) {
            const double xn = x - fx / dfx;
            if (lo < xn && xn < hi && hi - lo <= 0.5 * width) {
                x = xn;
                step_ok = 1;
            }
        }
        if (!step_ok) {
            x = 0.5 * (lo + hi);
        }
        width = hi - lo;
    }
    return x;
}

/* The roots of c in (0, bound) given its sorted critical points brk[0..nb-1] there. */
static int impactgen_roots_on(int d, const double *c, const double *brk, int nb, double bound, double *out)
{
    double dc[IMPACTGEN_MAX_POLY_DEGREE + 1];
    int i, n = 0;
    impactgen_derivative(d, c, dc);
    for (i = 0; i <= nb; ++i) {
        const double lo = i == 0 ? 0.0 : brk[i - 1];
        const double hi = i == nb ? bound : brk[i];
        const double flo = impactgen_horner(d, c, lo), fhi = impactgen_horner(d, c, hi);
        if (fhi == 0.0) {
            if (hi < bound) {
                out[n++] = hi;
            }
            continue;
        }
        if (flo != 0.0 && (flo < 0.0) != (fhi < 0.0)) {
            out[n++] = impactgen_refine(d, c, dc, lo, hi);
        }
    }
    return n;
}

/* GRAZING_TOL S(t), S(t) = 1 + sum_{k>=1} k |c_k| t^(k-1). */
static double impactgen_rate_tolerance(int d, const double *c, double t, double gtol)
{
    double s = 0.0;
    int k;
    for (k = d; k >= 1; --k) {
        s = s * t + k * fabs(c[k]);
    }
    return gtol * (1.0 + s);
}

IMPACTGEN_RT int impactgen_poly_crossing(int deg, const double *c_in, int on_guard, double gtol, double *t, double *rate,
                                         double *tol)
{
    double c[IMPACTGEN_MAX_POLY_DEGREE + 1], s[IMPACTGEN_MAX_POLY_DEGREE + 1];
    double ders[IMPACTGEN_MAX_POLY_DEGREE][IMPACTGEN_MAX_POLY_DEGREE + 1];
    double brk[IMPACTGEN_MAX_POLY_DEGREE + 1], nxt[IMPACTGEN_MAX_POLY_DEGREE + 1];
    double dp[IMPACTGEN_MAX_POLY_DEGREE + 1], ddp[IMPACTGEN_MAX_POLY_DEGREE + 1], ds[IMPACTGEN_MAX_POLY_DEGREE + 1];
    double bound, prev;
    int d = deg, m, j, k, nb = 0, i;
    if (deg < 0 || deg > IMPACTGEN_MAX_POLY_DEGREE) {
        return 0;
    }
    c[0] = 0.0;
    for (k = 0; k <= deg; ++k) {
        c[k] = c_in[k];
    }
    if (on_guard) {
        c[0] = 0.0;
    }
    while (d > 0 && c[d] == 0.0) {
        --d;
    }
    if (d <= 2) {
        const double c0 = c[0], c1 = d >= 1 ? c[1] : 0.0, c2 = d >= 2 ? c[2] : 0.0;
        *tol = gtol * impactgen_rate_scale(c0, c1, c2);
        return impactgen_first_crossing(c0, c1, c2, on_guard, *tol, t, rate);
    }
    if (on_guard) {
        const double tol0 = gtol * (1.0 + fabs(c[1]));
        if (c[1] > -tol0) {
            *t = 0.0;
            *rate = fabs(c[1]);
            *tol = tol0;
            return 1;
        }
        m = d - 1;
        for (k = 0; k <= m; ++k) {
            s[k] = c[k + 1]; /* p(t) / t */
        }
    } else {
        m = d;
        for (k = 0; k <= m; ++k) {
            s[k] = c[k];
        }
    }
    bound = impactgen_fujiwara_bound(m, s);
    if (!isfinite(bound) || !(bound > 0.0)) {
        return 0;
    }
    /* Critical points of s by the derivative cascade: ders[j] = s^(j). */
    for (k = 0; k <= m; ++k) {
        ders[0][k] = s[k];
    }
    for (j = 1; j < m; ++j) {
        impactgen_derivative(m - j + 1, ders[j - 1], ders[j]);
    }
    for (j = m - 1; j >= 1; --j) {
        const int n_new = impactgen_roots_on(m - j, ders[j], brk, nb, bound, nxt);
        for (i = 0; i < n_new; ++i) {
            brk[i] = nxt[i];
        }
        nb = n_new;
    }
    impactgen_derivative(d, c, dp);
    impactgen_derivative(d - 1, dp, ddp);
    impactgen_derivative(m, s, ds);
    prev = 0.0;
    for (i = 0; i <= nb; ++i) {
        const double x = i == nb ? bound : brk[i];
        if (impactgen_horner(m, s, x) >= 0.0) {
            const double tt = impactgen_horner(m, s, prev) < 0.0 ? impactgen_refine(m, s, ds, prev, x) : prev;
            *t = tt;
            *rate = impactgen_horner(d - 1, dp, tt);
            *tol = impactgen_rate_tolerance(d, c, tt, gtol);
            return 1;
        }
        if (i < nb) {
            const double curv = impactgen_horner(d - 2, ddp, x);
            const double tl = impactgen_rate_tolerance(d, c, x, gtol);
            if (curv < 0.0 && impactgen_horner(d, c, x) >= -(tl * tl) / (2.0 * fabs(curv))) {
                *t = x;
                *rate = 0.0;
                *tol = tl;
                return 1;
            }
        }
        prev = x;
    }
    return 0;
}
