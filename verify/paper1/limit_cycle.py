"""Paper 1, Fig. 5 and §VI: the disk on the parabola released from rest settles on a periodic orbit.

Two geometries (issue 32 §1): ``true``, the built-in ``disk_on_parabola`` (the disk touches
y = κx² where its centre is R along the normal from the foot point, derive/surfaces.py (S1)-(S3);
numerical flights, the full post-impact state as the section, derive.return_maps.FullSection, on
the compiled impact map), and ``vertical``, ``disk_on_parabola_vertical`` (the centre R vertically
above the parabola, closed-form flights, the reduced section of derive.orbits.poincare_step). The
paper gives no parabola model; the vertical offset is its small-slope approximation, and
:func:`vertical_overlap` measures how far the approximate disk overlaps the surface.

Everything goes through the generic orbit analysis of :mod:`derive.stability`: a simulation from
the release (the constrained reset, paper 1 eq. 9, conserves energy on the fixed parabola: checked
along the run), the period read off the settled tail, damped Newton on P^p(s) - s on the release's
energy level (and, on the full section, on the guard), the multipliers with the energy direction's
quotient multiplier (and the full section's trivial one) separated, and a perturbation run of the
exact map.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import cache

import numpy as np

import derive
from derive import ImpactModel
from derive.orbits import AnalysisError, MapFailure
from derive.stability import (
    ConservedQuantity,
    PeriodicOrbit,
    conserved_along,
    orbit_from_trajectory,
    perturbation_test,
    poincare_step,
    release,
    settle_index,
    simulate,
)

#: geometry -> built-in model
GEOMETRIES = {"true": "disk_on_parabola", "vertical": "disk_on_parabola_vertical"}


@dataclass(frozen=True)
class DiskMap:
    """The uncontrolled impact-to-impact map of one geometry at one parameter set.

    Attributes:
        geometry: ``true`` or ``vertical``.
        model: the built-in model.
        step: the map with its Jacobian.
        value: the map without it (a run's next state; MapFailure when undefined).
        names: the section state's components.
        energy: the conserved energy on the state.
        constraints: the full section's guard equation (empty on the reduced section).
        release: the section state after the first impact of a release from rest at q0.
        roundoff: the relative accuracy of one evaluation (Newton's tolerance).
        mirror: the mirror x -> -x, theta -> -theta on the state (a diagonal of signs).
    """

    geometry: str
    model: ImpactModel
    step: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]
    value: Callable[[np.ndarray], np.ndarray]
    names: list[str]
    energy: ConservedQuantity
    constraints: tuple[ConservedQuantity, ...]
    release: Callable[[Sequence[float]], np.ndarray]
    roundoff: float
    mirror: np.ndarray


@cache
def disk_map(geometry: str = "true", parameters: tuple[float, ...] | None = None) -> DiskMap:
    """The map of ``geometry`` at ``parameters`` (default: the built-in's), built once."""
    from derive.return_maps import FullSection, release_full

    model = derive.load_builtin(GEOMETRIES[geometry])
    p = list(model.parameter_values if parameters is None else parameters)
    if geometry == "vertical":
        rp = poincare_step(model, parameters=p)

        value = rp.value
        assert value is not None  # (ReducedPoincare fills it in)

        def value_v(x: np.ndarray) -> np.ndarray:
            return value(x)

        return DiskMap(
            geometry,
            model,
            rp.step,
            value_v,
            list(rp.names),
            rp.energy,
            (),
            lambda q0: release(model, rp, list(q0)),
            rp.roundoff,
            np.array([-1.0 if n in ("x", "x_dot", "theta_dot") else 1.0 for n in rp.names]),
        )
    from impactgen.runtime import compiled

    fs = FullSection(model, ["surface"], parameters=p)
    fs.use_compiled(compiled.impact_map(model))

    def value_t(x: np.ndarray) -> np.ndarray:
        imp, nxt = fs.advance(x)
        if nxt is None:
            raise MapFailure(imp.message or f"status {imp.status}")
        return nxt

    return DiskMap(
        geometry,
        model,
        fs.step,
        value_t,
        list(fs.names),
        fs.energy,
        (fs.constraint("surface"),),
        lambda q0: release_full(model, fs, list(q0)),
        fs.roundoff,
        np.array([-1.0 if n in ("x", "x_dot", "theta_dot") else 1.0 for n in fs.names]),
    )


@dataclass(frozen=True)
class LimitCycle:
    """The settled orbit: the generic analysis plus the quantities paper 1 Fig. 5 is about."""

    geometry: str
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
def analyse(start: tuple[float, float] = (0.3, 1.0), bounces: int = 3000, geometry: str = "true") -> LimitCycle:
    """The settled orbit from a release (cached: the Fig. 5 and Fig. 6 claims share one run)."""
    dm = disk_map(geometry)
    x0 = dm.release([start[0], start[1], 0.0])
    traj = simulate(dm.step, x0, bounces)
    conserved, drift = conserved_along(dm.energy, traj)
    if not conserved:
        raise RuntimeError(f"the energy is not conserved along the run (drift {drift:.3g})")
    orbit = orbit_from_trajectory(dm.step, traj, [dm.energy], constraints=dm.constraints, roundoff=dm.roundoff)
    ix = dm.names.index("x")
    return LimitCycle(
        geometry,
        orbit,
        dm.names,
        [float(p[ix]) for p in orbit.points],
        drift,
        settle_index(traj, orbit),
        perturbation_test(dm.step, orbit, conserved=[dm.energy], constraints=dm.constraints),
        traj.states[:, dm.names.index("theta_dot")],
    )


def mirror_defect(lc: LimitCycle, samples: int = 20, seed: int = 0) -> tuple[float, float]:
    """(max |P(S x) - S P(x)| over states of the run, max |orbit point 1 - S orbit point 0|)."""
    dm = disk_map(lc.geometry)
    rng = np.random.default_rng(seed)
    traj = simulate(dm.step, dm.release([0.3, 1.0, 0.0]), 50)
    worst = 0.0
    for x in traj.states[rng.choice(len(traj.states), size=min(samples, len(traj.states)), replace=False)]:
        worst = max(worst, float(np.max(np.abs(dm.value(dm.mirror * x) - dm.mirror * dm.value(x)))))
    pts = lc.orbit.points
    return worst, float(np.max(np.abs(pts[1] - dm.mirror * pts[0]))) if len(pts) == 2 else float("inf")


#: Releases from rest for the scan of paper 1 Fig. 6's claim (x0, y0), all above the parabola.
SCAN = ((-0.9, 1.5), (-0.6, 0.8), (-0.3, 1.5), (0.15, 0.8), (0.6, 0.8), (0.9, 1.5))


def release_scan(bounces: int = 4000, geometry: str = "true") -> list[tuple[tuple[float, float], int, float, float]]:
    """Per release in :data:`SCAN`: (release, period, max |theta_dot| on the settled orbit, its spectral radius)."""
    dm = disk_map(geometry)
    iw = dm.names.index("theta_dot")
    out = []
    for x0, y0 in SCAN:
        traj = simulate(dm.step, dm.release([x0, y0, 0.0]), bounces)
        orbit = orbit_from_trajectory(dm.step, traj, [dm.energy], constraints=dm.constraints, roundoff=dm.roundoff)
        out.append(((x0, y0), orbit.period, float(np.max(np.abs(orbit.points[:, iw]))), orbit.spectral_radius_on_level))
    return out


def spins_of_run(dm: DiskMap, q0: Sequence[float], bounces: int) -> np.ndarray | None:
    """theta_dot after each impact of a run released from rest at q0 (value-only steps), or None
    when the run fails (no impact, a map failure)."""
    try:
        x = dm.release(q0)
    except (AnalysisError, MapFailure):  # a release that never reaches the parabola
        return None
    iw = dm.names.index("theta_dot")
    out = np.empty(bounces + 1)
    out[0] = x[iw]
    for k in range(bounces):
        try:
            x = dm.value(x)
        except MapFailure:
            return None
        if not np.all(np.isfinite(x)):
            return None
        out[k + 1] = x[iw]
    return out


def vertical_overlap(x: float, kappa: float = 1.0, radius: float = 0.1) -> float:
    """How far the vertical-offset disk, centred at (x, kappa x^2 + R), overlaps the parabola: R minus
    the centre's true distance from y = kappa s^2 (the nearest point by derive.surfaces)."""
    import sympy as sp

    from derive import surfaces

    s, k = sp.symbols("s kappa", real=True)
    parabola = surfaces.graph("overlap", k * s**2, s, [k])
    cx, cy = x, kappa * x * x + radius
    foot = surfaces.nearest_parameter(parabola, cx, cy, [kappa])
    distance = math.hypot(cx - foot, cy - kappa * foot * foot)
    return radius - distance
