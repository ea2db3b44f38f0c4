"""Orbit analysis of numerically integrated models on the compiled path (issue 15, sections 3 and 6):
the full-state section's step on the generated C impact map against the Python map (our own
Dormand–Prince with its variational equations, lambdified SymPy), the Python flight on dense mass
matrices of any size.  ``impactgen stability --backend c`` on the 5-link chain against a wall runs in
tests/verify/test_corpus.py (chain5_wall's plan), which derives that model once for all its commands.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import derive
from derive.poincare import OK, FlightEvaluator
from derive.return_maps import FullSection
from derive.zoo import n_link_pendulum
from impactgen.runtime.cbuild import ImpactMap, compiler
from tests.paths import TESTS
from tests.rk_helpers import Reference, build_lib, post_impact_starts

MODELS = TESTS / "models"

pytestmark = pytest.mark.skipif(compiler() is None, reason="no C compiler")


def test_full_section_step_compiled_against_python(tmp_path: Path) -> None:
    """chain3_wall's full-state step (projection, flight, reset) with its Jacobian: the compiled
    impact map and the Python map agree to 1e-9 in the state and 1e-6 in the Jacobian."""
    model = derive.load(MODELS / "chain3_wall.toml")
    lib = build_lib(model, tmp_path)
    python = FullSection(model, None)
    compiled = FullSection(model, None)
    compiled.use_compiled(ImpactMap(lib))
    assert compiled.compiled and not python.compiled
    for q, v, _ in post_impact_starts(model, lib, 10, seed=3)[:3]:
        x = np.concatenate([q, v])
        xp, jp = python.step(x)
        xc, jc = compiled.step(x)
        assert np.max(np.abs(xc - xp)) <= 1e-9 * (1 + np.max(np.abs(xp)))
        assert np.max(np.abs(jc - jp)) <= 1e-6 * max(1.0, np.max(np.abs(jp)))
        imp, nxt = compiled.advance(x)
        assert imp.status == OK and nxt is not None and np.max(np.abs(nxt - xc)) <= 1e-9 * (1 + np.max(np.abs(xc)))


def test_python_flight_with_a_dense_mass_matrix() -> None:
    """A 4-link pendulum (M dense, q_ddot not in closed form): the Python flight solves M q_ddot = F
    numerically and agrees with SciPy's DOP853 events to 1e-9."""
    model = n_link_pendulum(4)
    assert model.mechanics.accelerations is None
    fe = FlightEvaluator(model, t_max=10.0)
    ref = Reference(model)
    p = np.array(model.parameter_values)
    rng = np.random.default_rng(12)
    compared = 0
    while compared < 3:
        q, v = rng.uniform(-1.0, 1.0, 4), rng.normal(size=4)
        if fe.guard_value("floor", q, np.zeros(0), p) >= -0.05:
            continue
        expected = ref(q, v, np.zeros(0), p, 10.0)
        r = fe(q, v, [], p, jacobian=True)
        if expected is None:
            continue
        assert r.status == OK and r.t is not None and r.q is not None and r.qd is not None
        assert abs(r.t - expected[0]) <= 1e-9 * (1 + expected[0])
        assert np.max(np.abs(np.concatenate([r.q, r.qd]) - expected[1])) <= 1e-8
        assert r.jac_z is not None and np.isfinite(r.jac_z).all()
        compared += 1


# `impactgen stability` on the 5-link chain through the compiled full-state section: tests/verify/test_corpus.py
# (chain5_wall's plan).
