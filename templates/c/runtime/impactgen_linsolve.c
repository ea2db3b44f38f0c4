/* impactgen's C runtime: Cholesky solves (impactgen_linsolve.h). */
#include <math.h>

#include "impactgen_linsolve.h"

IMPACTGEN_RT int impactgen_cholesky_factor(int n, double *a)
{
    int i, j, k;
    for (j = 0; j < n; ++j) {
        double d = a[j * n + j], r;
        for (k = 0; k < j; ++k) {
            d -= a[j * n + k] * a[j * n + k];
        }
        if (!(d > 0.0)) {
            return 0;
        }
        r = 1.0 / sqrt(d);
        a[j * n + j] = r;
        for (i = j + 1; i < n; ++i) {
            double v = a[i * n + j];
            for (k = 0; k < j; ++k) {
                v -= a[i * n + k] * a[j * n + k];
            }
            a[i * n + j] = v * r;
        }
    }
    return 1;
}

IMPACTGEN_RT void impactgen_cholesky_subst(int n, const double *a, double *b)
{
    int i, k;
    for (i = 0; i < n; ++i) {
        for (k = 0; k < i; ++k) {
            b[i] -= a[i * n + k] * b[k];
        }
        b[i] *= a[i * n + i];
    }
    for (i = n - 1; i >= 0; --i) {
        for (k = i + 1; k < n; ++k) {
            b[i] -= a[k * n + i] * b[k];
        }
        b[i] *= a[i * n + i];
    }
}
