"""A parameter may stand wherever a number may (issue 12, item 1): as the restitution, as a guard
coefficient on its own (an incline h = k*x - y), as a constraint coefficient and as a symmetry
generator component; load, the reset law, every function spec, rendering and the compiled C work,
and the C Poincaré map agrees with the Python one."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import derive
from derive.poincare import PoincareMap
from derive.specs import model_specs
from impactgen.runtime import codegen
from impactgen.runtime.cbuild import CLibrary, build, compiler

INCLINE = """
name = "incline"
coordinates = ["x", "y", "theta"]
lagrangian = "m/2*(x_dot**2 + y_dot**2) + J/2*theta_dot**2 - m*g*y"

[parameters]
m = 1.0
g = 9.81
k = 0.5
e = 0.8
J = 0.01
R = 0.1

[[guards]]
name = "slope"
h = "{h}"
law = "newton"
restitution = "{e}"
{constraints}

[[symmetries]]
name = "spin"
generator = {{ theta = "{xi}" }}
"""

VARIANTS = {
    "restitution parameter": dict(h="k*x - y", e="e", constraints="", xi="1"),
    "bare coefficient": dict(h="k*x - y", e="0.8", constraints="", xi="1"),
    "constraint coefficient": dict(
        h="k*x - y", e="e", constraints='[[guards.constraints]]\nx = "1"\ny = "k"\ntheta = "R"', xi="1"
    ),
    "generator parameter": dict(h="k*x - y", e="e", constraints="", xi="R"),
}


@pytest.mark.parametrize("variant", list(VARIANTS))
def test_parameter_in_every_numeric_position(tmp_path: Path, variant: str) -> None:
    model = derive.loads(INCLINE.format(**VARIANTS[variant]))
    specs = {s.name for s in model_specs(model)}
    assert {"incline_slope_reset", "incline_slope_poincare", "incline_slope_poincare_jac_x"} <= specs
    pm = PoincareMap(model, ["slope"])
    # A post-impact state on the slope (x eliminated): y = 0.2, leaving it upwards and along it.
    x0 = np.array([0.2, 0.0, 1.0, 2.0, 0.3])[: len(pm.section.state)]  # type: ignore[union-attr]
    step = pm(x0, [], [([], [])])
    assert step.status == 0 and step.x is not None, step.message
    if compiler() is None:
        pytest.skip("no C compiler on this machine (CI always has one)")
    out = tmp_path / "incline"
    codegen.write_atomic(codegen.render(model), out)
    lib = CLibrary(out, build(out))
    c = lib.call("incline_slope_poincare", x0, [], [], [], model.parameter_values)
    assert c.status == 0
    assert np.allclose(c.outputs["x_next"], step.x, rtol=1e-12, atol=1e-12)


def test_show_names_newtons_law() -> None:
    """A Newton guard is labelled with Newton's rule, not as the paper's Weierstrass–Erdmann law."""
    from impactgen.cli.show import show

    text = show(derive.loads(INCLINE.format(**VARIANTS["restitution parameter"])))
    assert "reset (Newton's restitution law, fixed guard" in text and "e = e" in text
    assert "Weierstrass" not in text
    disk = show(derive.load_builtin("bouncing_disk"))
    assert "reset (constrained: symmetry-breaking constrained impact" in disk and "; energy balance):" in disk
