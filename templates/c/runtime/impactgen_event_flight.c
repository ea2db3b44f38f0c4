/* impactgen's C runtime: the numerical flow to an event (impactgen_event_flight.h). */
#include <float.h>
#include <math.h>

#include "impactgen_event_flight.h"

/* The state zt at tau of the step from z (k row 0 = f(z); overwrites rows 1 .. 12 of k): one
 * DOP853 step of length tau, as accurate as the integrator, and the event's value there. */
static double impactgen_event_at_(int dim, impactgen_rhs_fn f, impactgen_event_fn ev, const double *z, double tau,
                                  const double *u, const double *p, double *k, double *w, double *zt)
{
    int i;
    if (tau == 0.0) {
        for (i = 0; i < dim; ++i) {
            zt[i] = z[i];
        }
    } else {
        (void)impactgen_dop853_step(dim, f, u, p, z, tau, 1.0, 1.0, k, w, zt);
    }
    return ev(zt, u, p);
}

/* What impactgen_refine_crossing needs to evaluate the event at a time inside the step from z. */
typedef struct impactgen_event_ctx_ {
    int dim;
    impactgen_rhs_fn f;
    impactgen_event_fn ev;
    const double *z, *u, *p;
    double *k, *w, *zt;
} impactgen_event_ctx_;

static double impactgen_event_value_(void *ctx, double tau)
{
    impactgen_event_ctx_ *c = (impactgen_event_ctx_ *)ctx;
    return impactgen_event_at_(c->dim, c->f, c->ev, c->z, tau, c->u, c->p, c->k, c->w, c->zt);
}

IMPACTGEN_RT int impactgen_event_fly(int dim, impactgen_rhs_fn f, impactgen_event_fn ev, const double *z0,
                                     const double *u, const double *p, const impactgen_flight_options *o, double *work,
                                     double *t_hit, double *z_out)
{
    const int S = IMPACTGEN_RK_SAMPLES;
    /* work: the states z (the step's start), zn (its end), zt (inside it), fz = f(zn) and w
     * (scratch), the stages k, the dense output F, and es, the event at the S + 1 samples of a step. */
    double *z = work, *zn = z + dim, *zt = zn + dim, *fz = zt + dim, *w = fz + dim, *k = w + dim, *F = k + 16 * dim;
    double *es = F + 7 * dim;
    double e, en, t = 0.0, step;
    long taken = 0;
    int i, j, rejected = 0, nonfinite = 0;
    for (i = 0; i < dim; ++i) {
        z[i] = z0[i];
    }
    e = ev(z, u, p);
    f(z, u, p, k);
    for (i = 0; i < dim; ++i) {
        if (!isfinite(k[i])) {
            return IMPACTGEN_DOMAIN;
        }
    }
    step = o->h0 > 0.0 ? o->h0 : impactgen_dop853_first_step(dim, f, u, p, z, k, o->t_max, o->rtol, o->atol, w, fz);
    for (;;) {
        double hstep, err;
        if (!(t < o->t_max)) {
            return IMPACTGEN_NO_IMPACT;
        }
        if (taken >= o->max_steps) {
            return IMPACTGEN_STEP_LIMIT;
        }
        if (o->h_max > 0.0) {
            step = fmin(step, o->h_max);
        }
        if (step < 10.0 * (nextafter(t, INFINITY) - t)) {
            return nonfinite ? IMPACTGEN_DOMAIN : IMPACTGEN_STEP_UNDERFLOW;
        }
        hstep = fmin(step, o->t_max - t);
        err = impactgen_dop853_step(dim, f, u, p, z, hstep, o->rtol, o->atol, k, w, zn);
        ++taken;
        if (!(err < 1.0)) {
            /* Rejected (SciPy's factors: safety 0.9, at least 0.2); a non-finite state shrinks by 0.2. */
            nonfinite = !isfinite(err);
            step = hstep * (nonfinite ? 0.2 : fmax(0.2, 0.9 * pow(err, -1.0 / 8.0)));
            rejected = 1;
            continue;
        }
        nonfinite = 0;
        for (i = 0; i < dim; ++i) {
            fz[i] = k[12 * dim + i];
        }
        en = ev(zn, u, p);
        if (!isfinite(en)) {
            return IMPACTGEN_DOMAIN;
        }
        impactgen_dop853_dense(dim, f, u, p, z, zn, hstep, k, w, F);
        es[0] = e;
        es[S] = en;
        for (j = 1; j < S; ++j) {
            impactgen_dop853_eval(dim, dim, z, F, (double)j / S, zt);
            es[j] = ev(zt, u, p);
        }
        for (j = 1; j <= S; ++j) {
            double lo, hi, glo, ghi;
            if (!(es[j - 1] < 0.0 && es[j] >= 0.0)) {
                continue;
            }
            lo = hstep * (double)(j - 1) / S;
            hi = j == S ? hstep : hstep * (double)j / S;
            glo = j > 1 ? impactgen_event_at_(dim, f, ev, z, lo, u, p, k, w, zt) : e;
            ghi = j < S ? impactgen_event_at_(dim, f, ev, z, hi, u, p, k, w, zt) : en;
            if (!(glo < 0.0 && ghi >= 0.0)) {
                /* the interpolant's sign change is not confirmed by the steps: the step's ends */
                if (!(e < 0.0 && en >= 0.0)) {
                    continue;
                }
                lo = 0.0;
                glo = e;
                hi = hstep;
                ghi = en;
            }
            {
                impactgen_event_ctx_ c;
                c.dim = dim;
                c.f = f;
                c.ev = ev;
                c.z = z;
                c.u = u;
                c.p = p;
                c.k = k;
                c.w = w;
                c.zt = zt;
                hi = impactgen_refine_crossing(impactgen_event_value_, &c, t, lo, glo, hi, ghi);
                if (hi < 0.0) {
                    return IMPACTGEN_DOMAIN;
                }
            }
            (void)impactgen_event_at_(dim, f, ev, z, hi, u, p, k, w, zt);
            for (i = 0; i < dim; ++i) {
                if (!isfinite(zt[i])) {
                    return IMPACTGEN_DOMAIN;
                }
                z_out[i] = zt[i];
            }
            *t_hit = t + hi;
            return IMPACTGEN_OK;
        }
        /* Accepted without an event: SciPy's growth (safety 0.9, at most 10, at most 1 after a rejection). */
        t += hstep;
        for (i = 0; i < dim; ++i) {
            z[i] = zn[i];
            k[i] = fz[i];
        }
        e = en;
        {
            double factor = err == 0.0 ? 10.0 : fmin(10.0, 0.9 * pow(err, -1.0 / 8.0));
            if (rejected) {
                factor = fmin(1.0, factor);
            }
            step = hstep * factor;
            rejected = 0;
        }
    }
}
