"""Shared by the numerical-flight tests: the corpus models whose flight is numerical, a build
helper, SciPy's reference flight with events and post-impact starts."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import sympy as sp
from scipy.integrate import solve_ivp

import derive
from impactgen.runtime import codegen, compiled
from impactgen.runtime.cbuild import CLibrary
from tests.paths import TESTS
from verify.reference import sample_impacts

MODELS = TESTS / "models"
OK = codegen.STATUS["IMPACTGEN_OK"]


def _generated_numerical(path: Path) -> bool:
    """A corpus model whose generated code has a numerical flight (not a model in the time t, and
    not a walker: these helpers' SciPy reference has no guard conditions or position maps, and
    tests/verify/test_walkers.py checks the walkers' generated code)."""
    model = derive.load(path)
    walker = any(g.position_map is not None or g.extended is not None or g.when is not None for g in model.guards)
    if model.time is not None or walker:
        return False
    return not derive.derivation(model).closed_form  # (derive.specs emits NAME_rk_flight exactly then)


#: The corpus models with a generated numerical flight.
NUMERICAL = [f.stem for f in sorted(MODELS.glob("*.toml")) if _generated_numerical(f)]


def build_lib(model: derive.ImpactModel, tmp: Path) -> CLibrary:
    """The model's compiled library from impactgen.runtime.compiled's cache (one per test run, shared by
    the test modules and workers: tests/conftest.py), so that a corpus model used by several
    modules is rendered and compiled once.  ``tmp`` is unused (kept for the callers)."""
    return compiled.library(model)


class Reference:
    """SciPy's DOP853 with terminal upward events on every guard, from the SymPy model."""

    def __init__(self, model: derive.ImpactModel) -> None:
        mech = model.mechanics
        self.n = len(model.coordinates)
        z = [*model.coordinates, *model.velocities]
        args = [*z, *model.controls, *model.parameters]
        self.mf = sp.lambdify(args, sp.Matrix.hstack(sp.Matrix(mech.mass_matrix), sp.Matrix(mech.forcing)))
        self.guards = [sp.lambdify(args, g.h) for g in model.guards]

    def rhs(self, z: np.ndarray, extra: list[float]) -> np.ndarray:
        a = np.asarray(self.mf(*z, *extra), dtype=float)
        return np.concatenate([z[self.n :], np.linalg.solve(a[:, : self.n], a[:, self.n])])

    def __call__(
        self, q: np.ndarray, v: np.ndarray, u: np.ndarray, p: np.ndarray, t_max: float, tol: float = 1e-13, **kw: float
    ) -> tuple[float, np.ndarray, int] | None:
        extra = [*u, *p]
        events = []
        for g in self.guards:

            def ev(t: float, z: np.ndarray, g=g) -> float:
                return float(g(*z, *extra))

            ev.terminal, ev.direction = True, 1  # type: ignore[attr-defined]
            events.append(ev)
        sol = solve_ivp(
            lambda t, z: self.rhs(z, extra),
            (0.0, t_max),
            np.concatenate([q, v]),
            method="DOP853",
            rtol=tol,
            atol=tol,
            events=events,
            **kw,
        )
        hits = [(te[0], ze[0], k) for k, (te, ze) in enumerate(zip(sol.t_events, sol.y_events, strict=True)) if te.size]
        return min(hits, key=lambda h: h[0]) if hits else None


def post_impact_starts(
    model: derive.ImpactModel, lib: CLibrary, count: int, seed: int
) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Post-impact states on the first guard (the C reset of seeded approaching states), where the
    other guards are not crossed (the sampler places a dumbbell's first end on the floor whatever
    its second end does)."""
    g = model.guards[0].name
    p = np.array(model.parameter_values)
    out = []
    for q, vm, u, _ in sample_impacts(model, g, count, seed=seed, moving=False):
        r = lib.call(f"{model.name}_{g}_reset", q, vm, u, np.zeros_like(u), p)
        others = [lib.call(f"{model.name}_{o.name}_h", q, u, p).outputs["h"][0] for o in model.guards[1:]]
        if r.status == OK and all(h < 0 for h in others):
            out.append((np.asarray(q, float), r.outputs["qd_plus"], np.asarray(u, float)))
    return out
