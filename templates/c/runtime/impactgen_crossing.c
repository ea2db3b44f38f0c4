/* impactgen's C runtime: first contact of a quadratic (impactgen_crossing.h). */
#include <math.h>

#include "impactgen_crossing.h"

IMPACTGEN_RT int impactgen_first_crossing(double c0, double c1, double c2, int on_guard, double tol_r, double *t,
                                          double *rate)
{
    double disc, sq, tt;
    if (on_guard) {
        if (c1 > -tol_r) {
            *t = 0.0;
            *rate = fabs(c1);
            return 1;
        }
        if (c2 > 0.0) {
            *t = -c1 / c2;
            *rate = -c1;
            return 1;
        }
        return 0;
    }
    if (c2 == 0.0) {
        if (c1 > 0.0 && c0 <= 0.0) {
            *t = -c0 / c1;
            *rate = c1;
            return 1;
        }
        return 0;
    }
    disc = c1 * c1 - 4.0 * c0 * c2;
    if (disc < 0.0) {
        if (disc >= -tol_r * tol_r && c1 > 0.0 && c2 < 0.0) {
            *t = -c1 / (2.0 * c2);
            *rate = 0.0;
            return 1;
        }
        return 0;
    }
    sq = sqrt(disc);
    if (c1 >= 0.0) {
        double den = c1 + sq;
        if (den <= 0.0) {
            return 0;
        }
        tt = -2.0 * c0 / den;
    } else {
        if (c2 <= 0.0) {
            return 0;
        }
        tt = (-c1 + sq) / (2.0 * c2);
    }
    if (tt >= 0.0) {
        *t = tt;
        *rate = sq;
        return 1;
    }
    return 0;
}

IMPACTGEN_RT double impactgen_rate_scale(double c0, double c1, double c2)
{
    return 1.0 + fabs(c1) + 2.0 * sqrt(fabs(c0 * c2));
}
