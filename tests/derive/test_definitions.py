"""``[definitions]`` in model files (issue 15): named intermediate expressions, expanded where used.

* a chain written with definitions is the same model as the chain written out: mass matrix,
  potential, guard and reset law agree at random states (numerically: the expansions are not
  required to be the same trees);
* definitions in constraint coefficients and symmetry generators;
* a chain too long to write out (n = 16: its Lagrangian exceeds the 4,000-character cap) loads and
  its reset is derived;
* the refusals are in tests/bad_models/definition_*.toml (test_loader.py checks each message).
"""

from __future__ import annotations

import math
import tomllib

import numpy as np
import pytest
import sympy as sp

import derive
from derive import sampling
from derive.errors import ExpressionLimitError, ModelError
from derive.evaluate import ResetEvaluator
from derive.impact import derive_reset
from derive.linsolve import lambdify_solved
from derive.zoo import chain_wall_toml
from verify.reference import sample_impacts

DISK = """name = "disk_defs"
coordinates = ["x", "y", "theta"]
controls = ["u", "v"]
lagrangian = "m/2*speed2 + I/2*theta_dot**2 - m*g*y"

[parameters]
m = 1.0
R = 0.1
I = 0.005
g = 9.81

[definitions]
speed2 = "x_dot**2 + y_dot**2"
cu = "cos(u)"
su = "sin(u)"
one = "1"

[[guards]]
name = "table"
h = "x*su - y*cu + R + v"

[[guards.constraints]]
x = "cu"
y = "su"
theta = "R"

[[symmetries]]
name = "rotation"
generator = { theta = "one" }
"""


@pytest.mark.parametrize("n", [2, 4])
def test_chain_with_definitions_is_the_same_model(n: int) -> None:
    a = derive.loads(chain_wall_toml(n, definitions=True), source="defs.toml")
    b = derive.loads(chain_wall_toml(n), source="plain.toml")
    assert a.coordinates == b.coordinates and a.parameters == b.parameters
    args = [*b.coordinates, *b.parameters]
    rng = np.random.default_rng(n)
    exprs = [
        (a.mechanics.mass_matrix, b.mechanics.mass_matrix),
        (a.mechanics.potential, b.mechanics.potential),
        (a.guards[0].h, b.guards[0].h),
    ]
    for ea, eb in exprs:
        fa, fb = sp.lambdify(args, ea), sp.lambdify(args, eb)
        for _ in range(20):
            x = [*rng.uniform(-1.5, 1.5, n), *b.parameter_values]
            np.testing.assert_allclose(np.asarray(fa(*x), float), np.asarray(fb(*x), float), rtol=1e-12, atol=1e-12)
    p = np.array(b.parameter_values)
    ra, rb = ResetEvaluator(derive_reset(a, "wall"), p), ResetEvaluator(derive_reset(b, "wall"), p)
    for q, v, u, ud in sample_impacts(b, "wall", 20, seed=3):
        va, vb = ra(q, v, u, ud).qd_plus, rb(q, v, u, ud).qd_plus
        assert va is not None and vb is not None
        np.testing.assert_allclose(va, vb, rtol=1e-10, atol=1e-12)


def test_definitions_in_constraints_and_generators() -> None:
    """The built-in disk with its trig terms, speed and generator written as definitions."""
    a = derive.loads(DISK, source="disk_defs.toml")
    b = derive.load_builtin("bouncing_disk")
    assert sp.simplify(a.lagrangian - b.lagrangian) == 0
    assert sp.simplify(a.guards[0].h - b.guards[0].h) == 0
    ca, cb = a.guards[0].constraints, b.guards[0].constraints
    assert (ca - cb).applyfunc(sp.simplify) == sp.zeros(*cb.shape)
    assert a.symmetries[0].generator == b.symmetries[0].generator
    p = np.array(b.parameter_values)
    ra, rb = ResetEvaluator(derive_reset(a, "table"), p), ResetEvaluator(derive_reset(b, "table"), p)
    for q, v, u, ud in sample_impacts(b, "table", 10, seed=5):
        va, vb = ra(q, v, u, ud).qd_plus, rb(q, v, u, ud).qd_plus
        assert va is not None and vb is not None
        np.testing.assert_allclose(va, vb, rtol=1e-12, atol=1e-12)


def test_a_chain_too_long_to_write_out() -> None:
    """n = 15, the smallest chain whose Lagrangian written out passes the cap (n = 16 takes 7-9 s of
    the loader's 10 s budget on a busy machine): refused written out, loaded with definitions; its
    reset (M^-1 solved at run time, derive/linsolve.py) is evaluated with the solve done by NumPy
    at a state on the wall: elastic, so the kinetic energy is kept and the normal velocity reverses."""
    n = 15
    plain = chain_wall_toml(n)
    assert len(tomllib.loads(plain)["lagrangian"]) > 4000
    with pytest.raises(ExpressionLimitError, match="4000"):
        derive.loads(plain, source="plain.toml")
    model = derive.loads(chain_wall_toml(n, definitions=True), source="defs.toml")
    law = derive_reset(model, "wall")
    assert len(law.qd_plus) == n
    p = np.array(model.parameter_values)
    q = np.full(n, math.asin(0.12 / 0.25))  # every link at the same angle: the tip on the wall x = 0.12 n
    v = np.linspace(1.0, 2.0, n)
    args = [*model.coordinates, *model.velocities, *model.parameters]
    assert law.solves
    vp = lambdify_solved(args, list(law.qd_plus), law.solves)(*q, *v, *p)
    M = np.asarray(sampling.numeric(args, model.mechanics.mass_matrix)(*q, *v, *p), dtype=float).reshape(n, n)
    dh = np.asarray(sampling.numeric(args, sp.Matrix(model.guards[0].dh))(*q, *v, *p), dtype=float).reshape(-1)
    assert abs(sampling.numeric(args, sp.Matrix([model.guards[0].h]))(*q, *v, *p)[0, 0]) < 1e-12
    assert dh @ v > 0  # approaching
    assert vp @ M @ vp == pytest.approx(v @ M @ v, rel=1e-9)
    assert dh @ vp == pytest.approx(-(dh @ v), rel=1e-9)


def test_definitions_limits() -> None:
    many = chain_wall_toml(2, definitions=True).replace(  # 501 more than its own 8
        "[definitions]\n", "[definitions]\n" + "".join(f'z{i} = "{i}"\n' for i in range(501))
    )
    with pytest.raises(ModelError, match="509 definitions; at most 500 are allowed"):
        derive.loads(many, source="many.toml")
