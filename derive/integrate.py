"""Numerical flight maps with event location, for flows that are not polynomial.

Choice: our own Dormand–Prince 5(4) Runge–Kutta (the pair behind MATLAB's
ode45 and SciPy's RK45) rather than a CasADi integrator, because CasADi's
integrators have no event location and the impact time must be found to
rounding accuracy for the Poincaré map and its Jacobian.

* Step control on the state only, mixed tolerance ``atol + rtol |z|`` with
  :data:`RTOL` = :data:`ATOL` = 1e-12, step at most (t_max / 64).
* Events: guard g is hit in a step when h_g goes from < 0 to >= 0.  The hit
  time tau in the step is refined by a safeguarded Newton/regula-falsi
  iteration on h(RK(z_n, tau)), where RK(z_n, tau) is a single Dormand–Prince
  step of length tau from the step start, so the event is located to the
  integrator's accuracy rather than an interpolant's (|h| <= 1e-14 scale).
* Variational equations: with ``stm=True`` the state-transition matrix
  Phi = dz(t)/dz0 is integrated alongside (dPhi/dt = Df(z) Phi) with the same
  steps; :mod:`derive.poincare` then forms the Jacobian through the impact
  time (the saltation form dz1/dz0 = (I - f h_z / (h_z f)) Phi).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

RTOL = 1e-12
ATOL = 1e-12

# Dormand–Prince 5(4) tableau.
_C = np.array([0.0, 1 / 5, 3 / 10, 4 / 5, 8 / 9, 1.0, 1.0])
_A = [
    [],
    [1 / 5],
    [3 / 40, 9 / 40],
    [44 / 45, -56 / 15, 32 / 9],
    [19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729],
    [9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656],
    [35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84],
]
_B5 = np.array([35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84, 0.0])
_B4 = np.array([5179 / 57600, 0.0, 7571 / 16695, 393 / 640, -92097 / 339200, 187 / 2100, 1 / 40])

Rhs = Callable[[np.ndarray], np.ndarray]


def dp_step(f: Rhs, z: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """One Dormand–Prince step: (5th-order result, error estimate)."""
    k = [f(z)]
    for i in range(1, 7):
        zi = z + h * sum(a * kj for a, kj in zip(_A[i], k, strict=False))
        k.append(f(zi))
    ks = np.array(k)
    z5 = z + h * (_B5 @ ks)
    z4 = z + h * (_B4 @ ks)
    return z5, z5 - z4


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
        n_state: the leading components used for error control (the state proper).
        t_max: give up after this time (returns index -1).

    Returns:
        The :class:`Event`.
    """
    t, z = 0.0, z0.astype(float).copy()
    # A start on a guard (|h| at rounding level: a flight leaving it after an impact) counts as
    # just inside it, so that a return within the first step is a crossing even when the
    # projection left h = +1e-17.
    h_vals = [-0.0 if abs(v) <= _on_guard_scale(z) else v for v in (g(z) for g in guards)]
    h_vals = [-1e-300 if v == 0.0 else v for v in h_vals]
    step = min(1e-3, t_max / 64)
    h_max = t_max / 64
    while t < t_max:
        step = min(step, t_max - t, h_max)
        z_new, err = dp_step(f, z, step)
        scale = atol + rtol * np.maximum(np.abs(z[:n_state]), np.abs(z_new[:n_state]))
        e = float(np.sqrt(np.mean((err[:n_state] / scale) ** 2)))
        if not np.isfinite(e):
            step *= 0.25
            if step < 1e-14:
                raise FloatingPointError("the flow is not finite")
            continue
        if e > 1.0:
            step *= max(0.2, 0.9 * e ** (-1 / 5))
            continue
        new_vals = [g(z_new) for g in guards]
        crossed = [i for i, (a, b) in enumerate(zip(h_vals, new_vals, strict=True)) if a < 0.0 <= b]
        if crossed:
            best: tuple[float, int, np.ndarray] | None = None
            for i in crossed:
                tau, z_hit = _refine(f, z, step, guards[i])
                cond = conditions[i] if conditions is not None else None
                if cond is not None and not cond(z_hit) > 0.0:
                    continue  # not an impact there (a walker's scuff): passed over
                if best is None or tau < best[0]:
                    best = (tau, i, z_hit)
            if best is not None:
                return Event(best[1], t + best[0], best[2])
        t, z, h_vals = t + step, z_new, new_vals
        step *= min(5.0, 0.9 * max(e, 1e-10) ** (-1 / 5))
    return Event(-1, t, z)


def _on_guard_scale(z: np.ndarray) -> float:
    """|h| at most this counts as a start on the guard for event location (rounding level)."""
    return 1e-12 * (1.0 + float(np.abs(z).max()))


def _refine(f: Rhs, z: np.ndarray, step: float, g: Callable[[np.ndarray], float]) -> tuple[float, np.ndarray]:
    """Locate the root of g(RK(z, tau)) in (0, step] by the Illinois method.

    A step that starts on the guard (g(z) = 0 up to rounding: a flight leaving it after an
    impact) and returns to it within the same step has a second root at tau ~ 0, which the
    bracket [0, step] would find first; the bracket then starts at the step's lowest sampled
    point of g instead (the motion first leaves the guard, then comes back)."""
    a, fa = 0.0, g(z)
    b, z_b = step, dp_step(f, z, step)[0]
    fb = g(z_b)
    if fb == 0.0:
        return b, z_b
    if abs(fa) <= _on_guard_scale(z):
        for k in range(1, 33):
            tau = step * k / 33.0
            g_tau = g(dp_step(f, z, tau)[0])
            if g_tau < fa:
                a, fa = tau, g_tau
        tau = step / 33.0
        for _ in range(60):  # a bump shorter than the first sample: look closer to the start
            if fa < 0.0:
                break
            tau *= 0.5
            g_tau = g(dp_step(f, z, tau)[0])
            if g_tau < 0.0:
                a, fa = tau, g_tau
        if fa >= 0.0:
            return 0.0, z.copy()  # it never leaves: a contact at the start (the caller tests the rate)
    side = 0
    c, z_c = b, z_b
    for _ in range(100):
        c = (a * fb - b * fa) / (fb - fa)
        if not a < c < b:
            c = 0.5 * (a + b)
        z_c = dp_step(f, z, c)[0]
        fc = g(z_c)
        if abs(fc) <= 1e-15 * (1.0 + float(np.abs(z_c).max())) or b - a <= 4e-16 * max(1.0, step):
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
