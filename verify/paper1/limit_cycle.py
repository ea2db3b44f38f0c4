"""Paper 1, Fig. 5 and §VI: the disk on the parabola released from rest settles on a periodic orbit.

Everything goes through the generic orbit analysis of :mod:`derive.stability`:
the uncontrolled Poincaré map of ``disk_on_parabola`` on its guard with the
cyclic coordinate theta dropped (:func:`derive.stability.poincare_step`), a
simulation from the release (the constrained reset, paper 1 eq. 9, conserves
energy on the fixed parabola: checked along the run), the period read off the
settled tail, damped Newton on P^p(s) - s on the release's energy level, the
multipliers with the energy direction's quotient multiplier separated, and a
perturbation run of the exact map.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import numpy as np

import derive
from derive import ImpactModel
from derive.stability import (
    PeriodicOrbit,
    ReducedPoincare,
    conserved_along,
    orbit_from_trajectory,
    perturbation_test,
    poincare_step,
    release,
    settle_index,
    simulate,
)


@dataclass(frozen=True)
class LimitCycle:
    """The settled orbit: the generic analysis plus the quantities paper 1 Fig. 5 is about."""

    orbit: PeriodicOrbit
    names: list[str]
    impact_x: list[float]
    energy_drift: float
    settle_bounces: int
    perturbed: str
    spins: np.ndarray  # theta_dot after each impact of the run

    @property
    def period(self) -> int:
        return self.orbit.period

    @property
    def state(self) -> np.ndarray:
        return self.orbit.points[0]

    @property
    def multipliers(self) -> np.ndarray:
        return self.orbit.multipliers

    @property
    def residual(self) -> float:
        return self.orbit.residual

    @property
    def energy_multiplier(self) -> complex:
        return self.orbit.conserved[0][1]


@cache
def _disk() -> tuple[ImpactModel, ReducedPoincare]:
    """The model and its reduced Poincaré map, built once for every analysis here."""
    model = derive.load_builtin("disk_on_parabola")
    return model, poincare_step(model)


@cache
def analyse(start: tuple[float, float] = (0.3, 1.0), bounces: int = 3000) -> LimitCycle:
    """The settled orbit from a release (cached: the Fig. 5 and Fig. 6 claims share one run)."""
    model, rp = _disk()
    x0 = release(model, rp, [start[0], start[1], 0.0])
    traj = simulate(rp.step, x0, bounces)
    conserved, drift = conserved_along(rp.energy, traj)
    if not conserved:
        raise RuntimeError(f"the energy is not conserved along the run (drift {drift:.3g})")
    orbit = orbit_from_trajectory(rp.step, traj, [rp.energy])
    ix = rp.names.index("x")
    return LimitCycle(
        orbit,
        rp.names,
        [float(p[ix]) for p in orbit.points],
        drift,
        settle_index(traj, orbit),
        perturbation_test(rp.step, orbit, conserved=[rp.energy]),
        traj.states[:, rp.names.index("theta_dot")],
    )


#: The mirror x -> -x, theta -> -theta on the reduced state (x, x_dot, y_dot, theta_dot).
MIRROR = np.array([-1.0, -1.0, 1.0, -1.0])


def mirror_defect(lc: LimitCycle, samples: int = 20, seed: int = 0) -> tuple[float, float]:
    """(max |P(S x) - S P(x)| over states of the run, max |orbit point 1 - S orbit point 0|)."""
    model, rp = _disk()
    rng = np.random.default_rng(seed)
    traj = simulate(rp.step, release(model, rp, [0.3, 1.0, 0.0]), 50)
    worst = 0.0
    for x in traj.states[rng.choice(len(traj.states), size=min(samples, len(traj.states)), replace=False)]:
        worst = max(worst, float(np.max(np.abs(rp.step(MIRROR * x)[0] - MIRROR * rp.step(x)[0]))))
    pts = lc.orbit.points
    return worst, float(np.max(np.abs(pts[1] - MIRROR * pts[0]))) if len(pts) == 2 else float("inf")


#: Releases from rest for the scan of paper 1 Fig. 6's claim (x0, y0), all above the parabola.
SCAN = ((-0.9, 1.5), (-0.6, 0.8), (-0.3, 1.5), (0.15, 0.8), (0.6, 0.8), (0.9, 1.5))


def release_scan(bounces: int = 4000) -> list[tuple[tuple[float, float], int, float, float]]:
    """Per release in :data:`SCAN`: (release, period, max |theta_dot| on the settled orbit, its spectral radius)."""
    model, rp = _disk()
    iw = rp.names.index("theta_dot")
    out = []
    for x0, y0 in SCAN:
        traj = simulate(rp.step, release(model, rp, [x0, y0, 0.0]), bounces)
        orbit = orbit_from_trajectory(rp.step, traj, [rp.energy])
        out.append(((x0, y0), orbit.period, float(np.max(np.abs(orbit.points[:, iw]))), orbit.spectral_radius_on_level))
    return out
