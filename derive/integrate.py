"""Event location on SciPy's DOP853, for the Python maps of flows that are not polynomial.

The Python flight maps of numerically integrated models (:mod:`derive.poincare`, the contact
phases of :mod:`derive.contact`) integrate with :class:`scipy.integrate.DOP853`: the same
tableau, error norm and step control as the generated C's flights (``templates/c/runtime/
impactgen_dop853.c``, which follows SciPy line by line), so that the Python and the C flights
take the same steps up to rounding.  Until issue 30 this module held a third integrator of its
own (a Dormand–Prince 5(4) pair); SciPy's integrator serves, and only the event location that
SciPy's ``solve_ivp(events=...)`` does not offer is here:

* a start on a guard (|h| at rounding level, a flight leaving it after an impact) counts as just
  inside it, so that a return within the first step is a crossing;
* guard conditions (``conditions``): a crossing where the guard's condition is not > 0 (a
  walker's scuff) is passed over, and the guard is armed again once it is below 0 — solve_ivp's
  events cannot pass over a root and stop at a later one of the same function;
* as the C runtime does (``IMPACTGEN_RK_SAMPLES``), the guards are sampled on the dense output
  at the interior points 1/4, 1/2, 3/4 of every step besides its ends, and the earliest sign
  change is refined by the Illinois variant of regula falsi on the dense output to a bracket of
  a few ulp of the time.

Error control is on every integrated component (with ``stm=True`` in the callers the
state-transition matrix Phi = dz(t)/dz0 rides along, dPhi/dt = Df(z) Phi), as in the C.
:data:`RTOL` = :data:`ATOL` = 1e-12 (``derive.specs.RK_RTOL``, ``RK_ATOL``).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

RTOL = 1e-12
ATOL = 1e-12
#: Guard samples per step (derive/specs.py RK_SAMPLES, the C runtime's IMPACTGEN_RK_SAMPLES).
SAMPLES = 4

Rhs = Callable[[np.ndarray], np.ndarray]
Dense = Callable[[float], np.ndarray]


@dataclass
class Event:
    """Where a numerical flight ended.

    Attributes:
        index: which guard was hit (index into the guard list), or -1 if none.
        t: the hit time (or the final time).
        z: the state at t (with the flattened STM appended if requested).
    """

    index: int
    t: float
    z: np.ndarray


def integrate_to_event(
    f: Rhs,
    z0: np.ndarray,
    guards: Sequence[Callable[[np.ndarray], float]],
    *,
    n_state: int,
    t_max: float,
    rtol: float = RTOL,
    atol: float = ATOL,
    conditions: Sequence[Callable[[np.ndarray], float] | None] | None = None,
) -> Event:
    """Integrate z' = f(z) from z0 until the first guard crosses from < 0 to >= 0 (where its
    condition, if ``conditions`` gives one, is > 0 at the crossing; a crossing elsewhere is passed
    over, and the guard is armed again once it is below 0).

    Args:
        f: right-hand side on the (possibly STM-augmented) state.
        z0: initial state.
        guards: h_g(z) for each guard.
        n_state: the leading components that are the state proper (the guards' on-guard scale).
        t_max: give up after this time (returns index -1).

    Returns:
        The :class:`Event`.

    Raises:
        FloatingPointError: the flow is not finite, or its step size underflows.
    """
    from scipy.integrate import DOP853

    z = np.asarray(z0, dtype=float).copy()
    if not np.all(np.isfinite(f(z))):
        raise FloatingPointError("the flow is not finite")
    scale = _on_guard_scale(z[:n_state])
    # A start on a guard counts as just inside it (module docstring).
    h0 = [float(g(z)) for g in guards]
    on_guard = [abs(v) <= scale for v in h0]
    h_vals = [-1e-300 if on else v for v, on in zip(h0, on_guard, strict=True)]
    solver = DOP853(lambda _t, y: f(y), 0.0, z, t_bound=t_max, rtol=rtol, atol=atol)
    while solver.status == "running":
        solver.step()
        if solver.status == "failed" or not np.all(np.isfinite(solver.y)):
            raise FloatingPointError(f"the flow is not finite ({solver.status}: step size {solver.step_size})")
        if not guards:
            continue
        dense = solver.dense_output()
        t_a, t_b = float(solver.t_old), float(solver.t)
        lo = t_a
        for k in range(1, SAMPLES + 1):
            hi = t_b if k == SAMPLES else t_a + (t_b - t_a) * k / SAMPLES
            z_hi = solver.y if k == SAMPLES else dense(hi)
            new_vals = [float(g(z_hi)) for g in guards]
            best: tuple[float, int, np.ndarray] | None = None
            for i, (a, b) in enumerate(zip(h_vals, new_vals, strict=True)):
                if not a < 0.0 <= b:
                    continue
                t_hit, z_hit = _refine(dense, guards[i], lo, hi, on_guard[i] and lo == 0.0)
                cond = conditions[i] if conditions is not None else None
                if cond is not None and not cond(z_hit) > 0.0:
                    continue  # not an impact there (a walker's scuff): passed over
                if best is None or t_hit < best[0]:
                    best = (t_hit, i, z_hit)
            if best is not None:
                return Event(best[1], best[0], best[2])
            h_vals, lo = new_vals, hi
        on_guard = [False] * len(guards)
    return Event(-1, float(solver.t), np.asarray(solver.y, dtype=float).copy())


def _on_guard_scale(z: np.ndarray) -> float:
    """|h| at most this counts as a start on the guard for event location (rounding level)."""
    return 1e-12 * (1.0 + float(np.abs(z).max(initial=0.0)))


def _refine(
    dense: Dense, g: Callable[[np.ndarray], float], a: float, b: float, from_guard: bool
) -> tuple[float, np.ndarray]:
    """The root of g(z(t)) in (a, b] on the dense output, by the Illinois method.

    ``from_guard``: the flight starts on this guard at ``a`` = 0 (g(z(0)) = 0 up to rounding) and
    is back on or beyond it at ``b``: a second root near 0 would be found first, so the bracket
    starts at the lowest of 33 samples of g instead (the motion first leaves the guard, then comes
    back), looking closer to the start when none is below 0; if g never goes below 0 the flight
    is a contact at the start (returned at t = 0; the caller tests the rate)."""
    z_b = dense(b)
    fa, fb = float(g(dense(a))), float(g(z_b))
    if fb == 0.0:
        return b, z_b
    if from_guard:
        # The start counts as exactly on the guard (as in the C runtime: c0 = 0), whatever the sign
        # of its rounding-level value: only a sample clearly below the guard (beyond the rounding
        # noise of h) starts the bracket, else a start a few ulp inside would bracket a root at ~0.
        z0 = dense(a)
        noise = 1e-15 * (1.0 + float(np.abs(z0).max()))
        start, fa = a, 0.0
        for k in range(1, 33):
            tau = start + (b - start) * k / 33.0
            g_tau = float(g(dense(tau)))
            if g_tau < min(fa, -noise):
                a, fa = tau, g_tau
        tau = (b - start) / 33.0
        for _ in range(60):  # a bump shorter than the first sample: look closer to the start
            if fa < 0.0:
                break
            tau *= 0.5
            g_tau = float(g(dense(start + tau)))
            if g_tau < -noise:
                a, fa = start + tau, g_tau
        if fa >= 0.0:
            return start, z0
    side = 0
    c, z_c = b, z_b
    for _ in range(100):
        c = (a * fb - b * fa) / (fb - fa)
        if not a < c < b:
            c = 0.5 * (a + b)
        z_c = dense(c)
        fc = float(g(z_c))
        if abs(fc) <= 1e-15 * (1.0 + float(np.abs(z_c).max())) or b - a <= 4e-16 * max(1.0, abs(b)):
            break
        if fc < 0.0:
            a, fa = c, fc
            if side == -1:
                fb *= 0.5
            side = -1
        else:
            b, fb = c, fc
            if side == 1:
                fa *= 0.5
            side = 1
    return c, z_c
