"""A parameter may stand wherever a number may (issue 12, item 1), as a property: Hypothesis draws model files
with, in each numeric position, either a parameter or a number (written as a TOML number or as an expression
string) and parameter defaults across their ranges, and each variant loads, derives (reset law, flight and
Poincaré specs), renders its C and CasADi sources, and has reset laws that depend on exactly the parameters
they should.  tests/derive/test_parameters_everywhere.py checks each position once by hand and compiles the C.

The positions: the guard's slope and offset (h = a*x - y + c), the restitution of Newton's law, the
coefficients of a rolling constraint dx + a dy + r dtheta (tangent to the slope), and the symmetry generator
component xi_theta."""

from __future__ import annotations

import json
from dataclasses import dataclass

import numpy as np
import pytest
import sympy as sp
from hypothesis import given, settings
from hypothesis import strategies as st

import derive
from derive.evaluate import OK, ResetEvaluator
from derive.impact import derive_reset, resets
from derive.poincare import PoincareMap
from derive.specs import model_specs
from impactgen.runtime import codegen
from tests.examples import examples

#: slow (make test only): twelve model variants derived and rendered
pytestmark = pytest.mark.slow

TEMPLATE = """
name = "incline"
coordinates = ["x", "y", "theta"]
lagrangian = "m/2*(x_dot**2 + y_dot**2) + J/2*theta_dot**2 - m*g*y"

[parameters]
m = {m!r}
g = {g!r}
k = {k!r}
d = {d!r}
e = {e!r}
J = {J!r}
R = {R!r}

[[guards]]
name = "slope"
h = "{a}*x - y + {c}"
{law}
{constraints}

[[symmetries]]
name = "spin"
generator = {{ theta = {xi} }}
"""

#: Ranges of the parameter defaults.
RANGES = {
    "m": (0.1, 10.0),
    "g": (0.5, 20.0),
    "k": (-1.5, 1.5),
    "d": (-1.0, 1.0),
    "e": (0.05, 1.0),
    "J": (1e-3, 1.0),
    "R": (0.05, 0.5),
}


@dataclass(frozen=True)
class Slot:
    """One numeric position: the parameter that may fill it, and what was drawn."""

    param: str
    value: float | None  # None: the parameter stands there

    @property
    def uses_param(self) -> bool:
        return self.value is None

    def expr(self) -> str:
        """As text inside an expression string."""
        return self.param if self.value is None else f"({self.value!r})"

    def toml(self, as_number: bool) -> str:
        """As a TOML value: a number, or an expression string."""
        if self.value is None:
            return f'"{self.param}"'
        return repr(self.value) if as_number else f'"{self.value!r}"'


@dataclass(frozen=True)
class Variant:
    defaults: dict[str, float]
    slope: Slot
    offset: Slot
    restitution: Slot | None  # None: the energy law
    rolling: Slot | None  # None: no constraint; else the dtheta coefficient
    generator: Slot
    numbers_as_toml: bool

    def text(self) -> str:
        law = ""
        if self.restitution is not None:
            law = f'law = "newton"\nrestitution = {self.restitution.toml(self.numbers_as_toml)}'
        constraints = ""
        if self.rolling is not None:
            slope = self.slope.toml(self.numbers_as_toml)
            constraints = (
                f"[[guards.constraints]]\nx = 1\ny = {slope}\ntheta = {self.rolling.toml(self.numbers_as_toml)}"
            )
        return TEMPLATE.format(
            **self.defaults,
            a=self.slope.expr(),
            c=self.offset.expr(),
            law=law,
            constraints=constraints,
            xi=self.generator.toml(self.numbers_as_toml),
        )

    def slot_value(self, slot: Slot, p: dict[str, float]) -> float:
        return p[slot.param] if slot.value is None else slot.value


def in_range(name: str) -> st.SearchStrategy[float]:
    """Numbers in a parameter's range; none below 1e-6 in magnitude but 0 (the parser refuses |x| < 1e-30)."""
    lo, hi = RANGES[name]
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False).map(lambda v: 0.0 if abs(v) < 1e-6 else v)


def slot(param: str, numbers: st.SearchStrategy[float]) -> st.SearchStrategy[Slot]:
    return st.one_of(st.just(Slot(param, None)), numbers.map(lambda v: Slot(param, v)))


@st.composite
def variants(draw: st.DrawFn) -> Variant:
    defaults = {name: draw(in_range(name)) for name in RANGES}
    return Variant(
        defaults=defaults,
        slope=draw(slot("k", in_range("k"))),
        offset=draw(slot("d", in_range("d"))),
        restitution=draw(st.none() | slot("e", in_range("e"))),
        rolling=draw(st.none() | slot("R", in_range("R"))),
        generator=draw(slot("R", st.sampled_from([-2.0, -0.5, 1.0, 3.0]) | in_range("R"))),
        numbers_as_toml=draw(st.booleans()),
    )


def reset_at(model: derive.ImpactModel, evaluator: ResetEvaluator, variant: Variant, p: dict[str, float]) -> np.ndarray:
    """q_dot^+ at x = 0 on the guard (y = c), approaching it: sigma^- = a*0.3 + 1 > 0."""
    c = variant.slot_value(variant.offset, p)
    pv = [p[s.name] for s in model.parameters]
    res = evaluator([0.0, c, 0.4], [0.3, -1.0, 0.5], p=pv)
    assert res.status == OK and res.qd_plus is not None, res.message
    return res.qd_plus


def changed(p: dict[str, float], name: str) -> dict[str, float]:
    """p with one parameter moved inside its range."""
    lo, hi = RANGES[name]
    q = dict(p)
    q[name] = p[name] - 0.4 * (hi - lo) if p[name] > (lo + hi) / 2 else p[name] + 0.4 * (hi - lo)
    return q


@settings(max_examples=examples(12), deadline=None)
@given(variant=variants())
def test_parameters_in_every_numeric_position(tmp_path_factory: pytest.TempPathFactory, variant: Variant) -> None:
    path = tmp_path_factory.mktemp("variant") / "incline.toml"
    path.write_text(variant.text())
    model = derive.load(str(path))
    assert [p.name for p in model.parameters] == list(RANGES)
    assert np.allclose(model.parameter_values, [variant.defaults[n] for n in RANGES], rtol=1e-15, atol=0)

    # Derive: the reset laws, and every function spec (flight and Poincaré maps included).
    law = resets(model)["slope"]
    assert law.kind == ("constrained" if variant.rolling is not None else "elastic")
    assert law.law == ("newton" if variant.restitution is not None else "energy")
    assert law.lam.rows == (1 if variant.rolling is not None else 0)
    specs = {s.name for s in model_specs(model)}
    expected = {
        "incline_eom",
        "incline_slope_h",
        "incline_slope_reset",
        "incline_slope_flight",
        "incline_slope_poincare",
        "incline_slope_poincare_jac_x",
    }
    assert expected <= specs, specs

    # Emit: the C and CasADi sources, the serialised CasADi functions and the manifest.
    files = codegen.render(model)
    c_src, h_src = files["incline.c"].decode(), files["incline.h"].decode()
    py_src = files["incline_casadi.py"].decode()
    for fname in expected:
        assert f"{fname}(" in c_src and f"{fname}(" in h_src, fname
        assert fname in py_src and f"casadi/{fname}.casadi" in files, fname
    manifest = json.loads(files["manifest.json"])
    assert manifest["abi"]["NP"] == len(RANGES) and expected <= {f["name"] for f in manifest["functions"]}
    assert "parameters (m, g, k, d, e, J, R)" in h_src

    # The Poincaré map steps from a post-impact state at the defaults (leaving the slope upwards).
    pm = PoincareMap(model, ["slope"])
    assert pm.section is not None
    a = variant.slot_value(variant.slope, variant.defaults)
    c = variant.slot_value(variant.offset, variant.defaults)
    full = {"x": 0.2, "y": a * 0.2 + c, "theta": 0.0, "x_dot": 1.0, "y_dot": 2.0 + 2 * abs(a), "theta_dot": 0.3}
    step = pm(np.array([full[s.name] for s in pm.section.state]), [], [([], [])])
    assert step.status == 0 and step.x is not None and np.all(np.isfinite(step.x)), step.message

    # A parameter matters exactly where it stands.
    evaluator = ResetEvaluator(law)
    p0 = dict(variant.defaults)
    base = reset_at(model, evaluator, variant, p0)

    def matters(name: str) -> bool:
        return not np.allclose(reset_at(model, evaluator, variant, changed(p0, name)), base, rtol=1e-9, atol=1e-12)

    assert matters("k") == variant.slope.uses_param
    assert not matters("d")  # the offset moves the guard, not its normal: the law at x = 0 is the same
    assert matters("e") == (variant.restitution is not None and variant.restitution.uses_param)
    if variant.rolling is not None:
        assert matters("R") == variant.rolling.uses_param
        assert matters("m") and matters("J")  # the rolling constraint couples translation and spin
    else:
        assert not matters("R") and not matters("m") and not matters("J")
    if variant.restitution is not None and not variant.restitution.uses_param:
        assert law.restitution is not None and float(law.restitution) == pytest.approx(variant.restitution.value)
    assert not matters("g")  # gravity is not in the reset law

    # The symmetry: the generator's parameter enters the momentum map J = J*xi_theta*theta_dot.
    (sym,) = model.symmetries
    names = {s.name: s for s in model.parameters}
    at = {s: v for s, v in zip(model.parameters, model.parameter_values, strict=True)}
    jmap = sym.momentum_map.xreplace({sp.Symbol("theta_dot", real=True): 1.0})
    moved = {**at, names["R"]: changed(p0, "R")["R"]}
    assert (abs(float(jmap.xreplace(at)) - float(jmap.xreplace(moved))) > 1e-9) == variant.generator.uses_param
    xi = variant.slot_value(variant.generator, variant.defaults)
    assert float(jmap.xreplace(at)) == pytest.approx(variant.defaults["J"] * xi, rel=1e-12)
    assert all(model.invariance["spin"].values())

    # The law derived again by kind agrees with the default one (derive_reset, not only resets).
    again = derive_reset(model, "slope", law.kind)
    assert list(again.qd_plus) == list(law.qd_plus)
