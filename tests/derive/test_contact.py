"""Persistent contact after a plastic sticking impact (issue 12, item 2): one status, CONTACT,
in every backend (the Python flight, the Python Poincaré map, the generated C flight and
Poincaré map), instead of GRAZING / "never reaches a guard" / a spurious re-impact.

Two models: paper 1's disk on a rough table with Newton's law (closed-form flight) and a rod
striking a rough floor with one end (numerical flight; DOP853 in C).  With e = 0 and no slip the
post-impact velocity is tangent to the guard and gravity pushes into it.
"""

from __future__ import annotations

import numpy as np
import pytest

import derive
from derive.evaluate import OK, ResetEvaluator
from derive.impact import derive_reset
from derive.poincare import CONTACT, FlightEvaluator, PoincareMap
from impactgen.runtime import codegen
from impactgen.runtime.cbuild import CLibrary, build, compiler
from tests.paths import TESTS

MODELS = TESTS / "models"


def _plastic(name: str) -> derive.ImpactModel:
    text = (MODELS / f"{name}.toml").read_text()
    text = text.replace("e = 0.7", "e = 0.0").replace("e = 0.5", "e = 0.0")
    return derive.loads(text)


@pytest.fixture(scope="module")
def libs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, tuple[derive.ImpactModel, CLibrary | None]]:
    out: dict[str, tuple[derive.ImpactModel, CLibrary | None]] = {}
    for name in ("disk_rough_newton", "rod_rough_floor"):
        model = _plastic(name)
        lib = None
        if compiler() is not None:
            d = tmp_path_factory.mktemp(name)
            codegen.write_atomic(codegen.render(model), d)
            lib = CLibrary(d, build(d))
        out[name] = (model, lib)
    return out


def test_disk_sticks_after_a_plastic_rough_impact(libs: dict) -> None:
    model, lib = libs["disk_rough_newton"]
    p = np.array(model.parameter_values)
    q, qd = np.array([0.0, 0.1, 0.0]), np.array([0.7, -2.0, 3.0])  # on the table (y = R), falling, spinning
    rr = ResetEvaluator(derive_reset(model, "table"), p)(q, qd)
    assert rr.status == OK and rr.qd_plus is not None
    v = rr.qd_plus
    assert abs(v[1]) < 1e-15 and abs(v[0] + 0.1 * v[2]) < 1e-14  # no rebound, rolling contact
    fl = FlightEvaluator(model)(q, v, [], p)
    assert fl.status == CONTACT and "persistent contact" in fl.message
    pm = PoincareMap(model, ["table"])
    x = np.array([q[0], q[2], *v])  # y eliminated
    assert pm(x, [], [([], [])]).status == CONTACT
    if lib is None:
        pytest.skip("no C compiler on this machine (CI always has one)")
    assert lib.call("disk_rough_newton_flight", q, v, [], p).status == CONTACT
    assert lib.call("disk_rough_newton_table_poincare", x, [], [], [], p).status == CONTACT


def test_rod_end_sticks_after_a_plastic_rough_impact(libs: dict) -> None:
    model, lib = libs["rod_rough_floor"]
    p = np.array(model.parameter_values)
    theta = -0.6
    q = np.array([0.0, -0.5 * np.sin(theta), theta])  # end_a on the floor: h = -y - (l/2) sin(theta) = 0
    qd = np.array([0.4, -2.0, 0.3])
    rr = ResetEvaluator(derive_reset(model, "end_a"), p)(q, qd)
    assert rr.status == OK and rr.qd_plus is not None
    v = rr.qd_plus
    # The striking end neither rebounds nor slips: its velocity is zero after the impact.
    assert abs(-v[1] - 0.5 * np.cos(theta) * v[2]) < 1e-14
    assert abs(v[0] - 0.5 * np.sin(theta) * v[2]) < 1e-14  # the end is at x + (l/2) cos(theta)
    # d2h/dt2 = g + (l/2) sin(theta) theta_dot^2 > 0 in free flight: gravity holds the end down.
    assert 9.81 + 0.5 * np.sin(theta) * v[2] ** 2 > 0
    fl = FlightEvaluator(model)(q, v, [], p)
    assert fl.status == CONTACT, fl.message
    if lib is None:
        pytest.skip("no C compiler on this machine (CI always has one)")
    assert lib.call("rod_rough_floor_flight", q, v, [], p).status == CONTACT
