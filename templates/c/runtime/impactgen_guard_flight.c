/* impactgen's C runtime: the numerical flight to the first guard (impactgen_guard_flight.h). */
#include <float.h>
#include <math.h>

#include "impactgen_guard_flight.h"

/* The state zt at tau of the step from z (k row 0 = f(z)): one DOP853 step of length tau, as
 * accurate as the integrator (the interpolant only brackets), and every guard's value there.
 * Overwrites rows 1 .. 12 of k. */
static void impactgen_guards_at_(const impactgen_guard_system *sys, const double *z, double tau, const double *u,
                                 const double *p, double *k, double *w, double *zt, double *ht)
{
    int i;
    if (tau == 0.0) {
        for (i = 0; i < sys->dim; ++i) {
            zt[i] = z[i];
        }
    } else {
        (void)impactgen_dop853_step(sys->dim, sys->rhs, u, p, z, tau, 1.0, 1.0, k, w, zt);
    }
    sys->guards(zt, u, p, ht);
}

/* What impactgen_refine_crossing needs to evaluate guard g at a time inside the step from z. */
typedef struct impactgen_guard_ctx_ {
    const impactgen_guard_system *sys;
    const double *z, *u, *p;
    double *k, *w, *zt, *ht;
    int g;
} impactgen_guard_ctx_;

static double impactgen_guard_value_(void *ctx, double tau)
{
    impactgen_guard_ctx_ *c = (impactgen_guard_ctx_ *)ctx;
    impactgen_guards_at_(c->sys, c->z, tau, c->u, c->p, c->k, c->w, c->zt, c->ht);
    return c->ht[c->g];
}

/* The upward crossing of guard g in [lo, hi] of the step from z (h_g(lo) = glo < 0 <= ghi =
 * h_g(hi)), refined on single DOP853 steps (impactgen_refine_crossing); -1 if h_g was not finite.
 * zt and ht are scratch (a state, every guard). */
static double impactgen_guard_refine_(const impactgen_guard_system *sys, const double *z, double t0, double lo,
                                      double glo, double hi, double ghi, int g, const double *u, const double *p,
                                      double *k, double *w, double *zt, double *ht)
{
    impactgen_guard_ctx_ c;
    c.sys = sys;
    c.z = z;
    c.u = u;
    c.p = p;
    c.k = k;
    c.w = w;
    c.zt = zt;
    c.ht = ht;
    c.g = g;
    return impactgen_refine_crossing(impactgen_guard_value_, &c, t0, lo, glo, hi, ghi);
}

IMPACTGEN_RT int impactgen_guard_fly(const impactgen_guard_system *sys, const double *tol, const double *z0,
                                     const double *u, const double *p, const impactgen_flight_options *o, double *work,
                                     double *t_hit, double *z_hit, int *guard)
{
    const int dim = sys->dim, ng = sys->n_guards, S = IMPACTGEN_RK_SAMPLES;
    /* work: the states z (the step's start), zn (its end), zt (at a time inside it), fz = f(zn) and
     * w (scratch), the stages k and the dense output F; then per guard its values h (at z), hn (at
     * zn), ht (at zt), the normal rates, the rates after the contact probe, the conditions act (at
     * z0) and wc (at zt), whether z0 is on the guard (on: 1.0 or 0.0), and hs, its values at the
     * S + 1 samples of the step (row j: the fraction j / S). */
    double *z = work, *zn = z + dim, *zt = zn + dim, *fz = zt + dim, *w = fz + dim, *k = w + dim, *F = k + 16 * dim;
    double *h = F + 7 * dim, *hn = h + ng, *ht = hn + ng, *rate = ht + ng, *rs = rate + ng, *act = rs + ng;
    double *wc = act + ng, *on = wc + ng, *hs = on + ng;
    double scale = 1.0, t = 0.0, step;
    long taken = 0;
    int i, g, rejected = 0, nonfinite = 0, first = 1;
    for (i = 0; i < dim; ++i) {
        z[i] = z0[i];
    }
    for (i = 0; i < sys->n; ++i) {
        scale = fmax(scale, 1.0 + fabs(z[i]));
    }
    sys->guards(z, u, p, h);
    if (sys->when) {
        sys->when(z, u, p, act);
    }
    for (g = 0; g < ng; ++g) {
        if (sys->when && !(act[g] > 0.0)) {
            continue; /* its condition does not hold: neither beyond the guard nor on it */
        }
        if (!(h[g] / scale < tol[0])) {
            return IMPACTGEN_DOMAIN; /* beyond a guard: h / (1 + max|q0|) >= GUARD_TOL (or not finite) */
        }
    }
    sys->rhs(z, u, p, k);
    for (i = 0; i < dim; ++i) {
        if (!isfinite(k[i])) {
            return IMPACTGEN_DOMAIN; /* the equations of motion are not defined at the start (M singular) */
        }
    }
    /* A start on a guard (derive/tolerances.py): moving into it is DOMAIN, tangent to it GRAZING. */
    sys->rates(z, u, p, rate);
    for (g = 0; g < ng; ++g) {
        on[g] = (!sys->when || act[g] > 0.0) && fabs(h[g] / scale) < tol[0] ? 1.0 : 0.0;
        if (on[g] != 0.0) {
            const double tol_r = tol[1] * (1.0 + fabs(rate[g]));
            if (rate[g] > tol_r) {
                return IMPACTGEN_DOMAIN;
            }
            if (rate[g] > -tol_r) {
                /* Tangent: persistent contact if the flow pushes into the guard (its rate after one
                 * step of IMPACTGEN_RK_PROBE exceeds the tolerance), else a grazing start. */
                (void)impactgen_dop853_step(dim, sys->rhs, u, p, z, fmin(IMPACTGEN_RK_PROBE, o->t_max), 1.0, 1.0, k, w,
                                            zt);
                sys->rates(zt, u, p, rs);
                return rs[g] > tol_r ? IMPACTGEN_CONTACT : IMPACTGEN_GRAZING;
            }
        }
    }
    step = o->h0 > 0.0 ? o->h0 : impactgen_dop853_first_step(dim, sys->rhs, u, p, z, k, o->t_max, o->rtol, o->atol, w, fz);
    for (;;) {
        double hstep, err, best_tau = 0.0;
        int best = -1, j;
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
        err = impactgen_dop853_step(dim, sys->rhs, u, p, z, hstep, o->rtol, o->atol, k, w, zn);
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
        sys->guards(zn, u, p, hn);
        /* Events: h_g sampled on the dense output at S - 1 interior points as well as at both ends,
         * so that a guard crossed and left within one step is seen; the earliest interval with an
         * upward sign change is confirmed and refined on single steps. */
        impactgen_dop853_dense(dim, sys->rhs, u, p, z, zn, hstep, k, w, F);
        for (g = 0; g < ng; ++g) {
            hs[g] = h[g];
            hs[S * ng + g] = hn[g];
        }
        for (j = 1; j < S; ++j) {
            impactgen_dop853_eval(sys->nz, dim, z, F, (double)j / S, zt);
            sys->guards(zt, u, p, hs + j * ng);
        }
        for (j = 1; j <= S && best < 0; ++j) {
            for (g = 0; g < ng; ++g) {
                double lo, hi, glo, ghi, tau;
                if (first && j == 1 && on[g] != 0.0 && !(hs[g] < 0.0) && hs[ng + g] >= 0.0) {
                    /* The flight leaves the guard it starts on and is back on its side h >= 0 at the
                     * first sample: a return within the first sample interval (a near-Zeno flight,
                     * shorter than h / S). Look for the dip closer to the start, halving tau (the
                     * motion leaves first, then comes back), and bracket the return from there, as
                     * derive/integrate.py's _refine does. */
                    double tau_dip = hstep / S;
                    int it;
                    for (it = 0; it < 60; ++it) {
                        tau_dip *= 0.5;
                        impactgen_guards_at_(sys, z, tau_dip, u, p, k, w, zt, ht);
                        if (ht[g] < 0.0) {
                            break;
                        }
                    }
                    if (ht[g] < 0.0) {
                        lo = tau_dip;
                        glo = ht[g];
                        hi = hstep / S;
                        impactgen_guards_at_(sys, z, hi, u, p, k, w, zt, ht);
                        ghi = ht[g];
                        if (glo < 0.0 && ghi >= 0.0) {
                            tau = impactgen_guard_refine_(sys, z, t, lo, glo, hi, ghi, g, u, p, k, w, zt, ht);
                            if (tau < 0.0) {
                                return IMPACTGEN_DOMAIN;
                            }
                            if (sys->when) {
                                impactgen_guards_at_(sys, z, tau, u, p, k, w, zt, ht);
                                sys->when(zt, u, p, wc);
                                if (!(wc[g] > 0.0)) {
                                    continue; /* not an impact where the condition fails (a scuff) */
                                }
                            }
                            if (best < 0 || tau < best_tau) {
                                best = g;
                                best_tau = tau;
                            }
                            continue;
                        }
                    }
                }
                if (!(hs[(j - 1) * ng + g] < 0.0 && hs[j * ng + g] >= 0.0)) {
                    continue;
                }
                lo = hstep * (double)(j - 1) / S;
                hi = j == S ? hstep : hstep * (double)j / S;
                glo = h[g];
                ghi = hn[g];
                if (j > 1) {
                    impactgen_guards_at_(sys, z, lo, u, p, k, w, zt, ht);
                    glo = ht[g];
                }
                if (j < S) {
                    impactgen_guards_at_(sys, z, hi, u, p, k, w, zt, ht);
                    ghi = ht[g];
                }
                if (!(glo < 0.0 && ghi >= 0.0)) {
                    /* The interpolant's sign change is not confirmed by the steps: fall back to the
                     * step's ends, or there is no crossing of this guard in the step. */
                    if (!(h[g] < 0.0 && hn[g] >= 0.0)) {
                        continue;
                    }
                    lo = 0.0;
                    glo = h[g];
                    hi = hstep;
                    ghi = hn[g];
                }
                tau = impactgen_guard_refine_(sys, z, t, lo, glo, hi, ghi, g, u, p, k, w, zt, ht);
                if (tau < 0.0) {
                    return IMPACTGEN_DOMAIN;
                }
                if (sys->when) {
                    impactgen_guards_at_(sys, z, tau, u, p, k, w, zt, ht);
                    sys->when(zt, u, p, wc);
                    if (!(wc[g] > 0.0)) {
                        continue; /* not an impact where the condition fails (a scuff): passed over */
                    }
                }
                if (best < 0 || tau < best_tau) {
                    best = g;
                    best_tau = tau;
                }
            }
        }
        if (best >= 0) {
            double st = 1.0;
            impactgen_guards_at_(sys, z, best_tau, u, p, k, w, zt, ht);
            for (i = 0; i < dim; ++i) {
                if (!isfinite(zt[i])) {
                    return IMPACTGEN_DOMAIN;
                }
            }
            sys->rates(zt, u, p, rate);
            if (fabs(rate[best]) <= tol[1] * (1.0 + fabs(rate[best]))) {
                return IMPACTGEN_GRAZING;
            }
            /* Another guard the hit is also on and approaches: a simultaneous impact. */
            for (i = 0; i < sys->n; ++i) {
                st = fmax(st, 1.0 + fabs(zt[i]));
            }
            if (sys->when) {
                sys->when(zt, u, p, wc);
            }
            for (g = 0; g < ng; ++g) {
                if (g != best && (!sys->when || wc[g] > 0.0) && fabs(ht[g] / st) < tol[0]
                    && rate[g] > tol[1] * (1.0 + fabs(rate[best]))) {
                    return IMPACTGEN_SIMULTANEOUS;
                }
            }
            *t_hit = t + best_tau;
            for (i = 0; i < dim; ++i) {
                z_hit[i] = zt[i];
            }
            *guard = best;
            return IMPACTGEN_OK;
        }
        /* Accepted without an event: SciPy's growth (safety 0.9, at most 10, at most 1 after a rejection). */
        first = 0;
        t += hstep;
        for (i = 0; i < dim; ++i) {
            z[i] = zn[i];
            k[i] = fz[i];
        }
        for (g = 0; g < ng; ++g) {
            h[g] = hn[g];
        }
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
