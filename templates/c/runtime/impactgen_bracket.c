/* impactgen's C runtime: the refinement of a crossing (impactgen_bracket.h). */
#include <float.h>
#include <math.h>

#include "impactgen_bracket.h"

IMPACTGEN_RT double impactgen_refine_crossing(impactgen_value_fn value, void *ctx, double t0, double lo, double glo,
                                              double hi, double ghi)
{
    int it, side = 0;
    for (it = 0; it < 200; ++it) {
        double mid, gm;
        if (hi - lo <= 2.0 * DBL_EPSILON * (t0 + hi)) {
            break;
        }
        mid = (lo * ghi - hi * glo) / (ghi - glo);
        if (it % 4 == 3 || !(mid > lo && mid < hi)) {
            mid = 0.5 * (lo + hi);
        }
        gm = value(ctx, mid);
        if (!isfinite(gm)) {
            return -1.0;
        }
        if (gm < 0.0) {
            lo = mid;
            glo = gm;
            if (side == -1) {
                ghi *= 0.5;
            }
            side = -1;
        } else {
            hi = mid;
            ghi = gm;
            if (side == 1) {
                glo *= 0.5;
            }
            side = 1;
            if (gm == 0.0) {
                break;
            }
        }
    }
    return hi;
}
