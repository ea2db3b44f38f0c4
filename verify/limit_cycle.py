"""Paper 1, Fig. 5: the disk on the parabola released from rest settles on a periodic orbit.

The constrained reset (paper 1, eq. 9) conserves energy on the fixed parabola (no
guard motion), so every orbit lies on an energy level and one multiplier is 1
(the energy direction); theta is cyclic (the rotation symmetry) and is dropped from
the state.  The orbit is located by Newton (least squares, since the fixed points form
a one-parameter family across energy levels) on P^p(s) - s with the generated-law
Jacobian of derive.poincare, started from the simulated trajectory.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

import derive
from derive.evaluate import ResetEvaluator
from derive.impact import derive_reset
from derive.poincare import FlightEvaluator, PoincareMap

KEEP = [0, 2, 3, 4]  # (x, x_dot, y_dot, theta_dot) of the section state (x, theta, x_dot, y_dot, theta_dot)


@dataclass(frozen=True)
class LimitCycle:
    period: int
    impact_x: list[float]
    state: np.ndarray
    multipliers: np.ndarray
    energy_multiplier: complex
    residual: float
    settle_bounces: int


def analyse(start: tuple[float, float] = (0.3, 1.0), bounces: int = 8000) -> LimitCycle:
    model = derive.load_builtin("disk_on_parabola")
    p = np.array(model.parameter_values)
    fl = FlightEvaluator(model)(np.array([start[0], start[1], 0.0]), np.zeros(3), [], p)
    assert fl.q is not None and fl.qd is not None
    r = ResetEvaluator(derive_reset(model, "surface"), p)(fl.q, fl.qd, [], [])
    assert r.qd_plus is not None
    pm = PoincareMap(model, ["surface"])
    x = np.array([fl.q[0], fl.q[2], *r.qd_plus])
    traj = [x]
    for _ in range(bounces):
        res = pm(x, [], [([], [])])
        if res.status != 0 or res.x is None:
            raise RuntimeError(f"the simulation stopped: {res.message}")
        x = res.x
        traj.append(x)
    # Period: the smallest p with the settled states repeating.
    tail = np.array(traj[-20:])
    period = next(q for q in range(1, 9) if np.max(np.abs(tail[-1, KEEP] - tail[-1 - q, KEEP])) < 1e-6)

    def step_p(s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        full = np.array([s[0], 0.0, s[1], s[2], s[3]])
        jac = np.eye(5)
        for _ in range(period):
            res = pm(full, [], [([], [])], jacobian=True)
            if res.x is None or res.jac_x is None:
                raise RuntimeError(f"no fixed point: the map failed during Newton ({res.message})")
            full, jac = res.x, res.jac_x @ jac
        return full[KEEP], jac[np.ix_(KEEP, KEEP)]

    s = traj[-1][KEEP].copy()
    for _ in range(20):
        f, jac = step_p(s)
        g = f - s
        if np.max(np.abs(g)) < 1e-13:
            break
        s = s - np.linalg.lstsq(jac - np.eye(4), g, rcond=None)[0]
    f, jac = step_p(s)
    residual = float(np.max(np.abs(f - s)))
    if residual > 1e-10:
        raise RuntimeError(f"no fixed point found: residual {residual:.3g}")
    mults = np.linalg.eigvals(jac)
    energy = mults[np.argmin(np.abs(mults - 1.0))]
    xs, full = [], np.array([s[0], 0.0, s[1], s[2], s[3]])
    for _ in range(period):
        xs.append(float(full[0]))
        full = pm(full, [], [([], [])]).x  # type: ignore[assignment]
    orbit = [s]
    full = np.array([s[0], 0.0, s[1], s[2], s[3]])
    for _ in range(period - 1):
        full = pm(full, [], [([], [])]).x  # type: ignore[assignment]
        orbit.append(full[KEEP])
    settle = next(
        (k for k, st in enumerate(traj) if min(float(np.max(np.abs(st[KEEP] - o))) for o in orbit) < 1e-6), len(traj)
    )
    return LimitCycle(period, xs, s, mults, energy, residual, settle)
