"""One clean error for every bad input (issue 11, item 4, the model side).

Numerically extreme input, models that used to pass validation and then crash the
derivation or the code generation, non-real constants, and the mass-matrix
conditioning: each either loads (and derives and generates) or raises one
``derive.errors`` class naming the part.  The catalogue files in
``tests/bad_models/`` cover the same classes through ``tests/derive/test_loader.py``.
"""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
import sympy as sp

import derive
import derive.impact
from derive import errors, sampling
from derive.expr import MAX_NAME_LENGTH, check_identifier
from derive.model import Guard, ImpactModel
from impactgen.runtime.codegen import CasadiPrinter, CPrinter, render
from tests.paths import ROOT

DISK = (ROOT / "derive" / "models" / "bouncing_disk.toml").read_text()

PLAIN = """name = "plain"
coordinates = ["x", "y"]
lagrangian = "{lag}"
[parameters]
m = {m}
[[guards]]
name = "floor"
h = "{h}"
"""


def plain(h: str = "-y", lag: str = "m*(x_dot**2 + y_dot**2)/2 - 9.81*m*y", m: str = "1.0") -> str:
    return PLAIN.format(h=h, lag=lag, m=m)


# ---------------------------------------------------------------- extreme numbers


@pytest.mark.parametrize(
    "h, cls, phrase",
    [
        ("5e-324*x - y", errors.ExpressionLimitError, "number literal '5e-324' is outside the range"),
        ("1e308*x - y", errors.ExpressionLimitError, "number literal '1e308' is outside the range"),
        ("sinh(1e200) + x - y", errors.ExpressionLimitError, "'1e200' is outside the range"),
        ("log(1e300)*x - y", errors.ExpressionLimitError, "'1e300' is outside the range"),
        ("sinh(1e30)*x - y", errors.NumericRangeError, "sinh(1000000000000000000000000000000) is not a finite real"),
        ("x/(1 - 1)", errors.ExpressionError, "division by zero"),
        ("(10**40)**3*x - y", errors.ExpressionLimitError, "after exact arithmetic"),
    ],
)
def test_extreme_literals_in_a_guard(h: str, cls: type[errors.ModelError], phrase: str) -> None:
    with pytest.raises(errors.ModelError) as info:
        derive.loads(plain(h=h), source="g.toml")
    assert type(info.value) is cls
    msg = str(info.value)
    assert phrase in msg and "g.toml" in msg and "model 'plain'" in msg
    assert "guards[0].h" in msg or "guard 'floor', h" in msg


@pytest.mark.parametrize("h", ["log(1e30)*x - y", "1e-30*x - y", "1e30*x - y", "0.0*x + x - y"])
def test_extreme_but_fine_literals_load(h: str) -> None:
    m = derive.loads(plain(h=h))
    assert derive.impact.resets(m)["floor"].qd_plus.shape == (2, 1)


@pytest.mark.parametrize("value", ["1e308", "1e300", "-1e31", "1e-31", "5e-324"])
def test_extreme_parameter_defaults_are_range_errors(value: str) -> None:
    with pytest.raises(errors.NumericRangeError) as info:
        derive.loads(plain(m=value))
    assert "parameter 'm'" in str(info.value) and "is outside" in str(info.value)


def test_extreme_parameter_via_python_api() -> None:
    x, y = sp.symbols("x y")
    xd, yd = sp.symbols("x_dot y_dot")
    with pytest.raises(errors.NumericRangeError, match="parameter 'k'"):
        ImpactModel("m", [x, y], (xd**2 + yd**2) / 2 - y, {"k": 1e300}, guards=[Guard("floor", -y)])


@pytest.mark.parametrize("rng", ["[-1e308, 1e308]", "[-1e31, 1.0]", "[0.0, 1e-300]"])
def test_extreme_domain(rng: str) -> None:
    text = plain() + f"[domain]\nx = {rng}\n"
    with pytest.raises(errors.NumericRangeError, match="its bounds must be within"):
        derive.loads(text)


def test_micro_scale_si_models_load() -> None:
    # A micro disk in SI units: inertia 5e-13 beside a mass of 1e-6; and a mass of 1e12 beside one of 1.
    micro = DISK.replace("I = 0.005", "I = 5e-13").replace("m = 1.0", "m = 1e-6").replace("R = 0.1", "R = 1e-6")
    m = derive.loads(micro)
    assert m.defaults[m.symbol("I")] == 5e-13
    law = derive.impact.resets(m)["table"]
    assert law.qd_plus.shape == (3, 1)
    heavy = plain(lag="(1e12*x_dot**2 + y_dot**2)/2 - 9.81*y")
    assert derive.loads(heavy).name == "plain"
    tiny = DISK.replace("I = 0.005", "I = 1e-13")
    assert derive.loads(tiny).defaults[derive.loads(tiny).symbol("I")] == 1e-13


# ---------------------------------------------------------------- mass matrix


def test_ill_conditioning_is_reported_as_conditioning() -> None:
    text = plain(lag="(x_dot**2 + y_dot**2)/2 + 0.999999999999999*x_dot*y_dot - 9.81*y")
    with pytest.raises(errors.MassConditioningError) as info:
        derive.loads(text)
    msg = str(info.value)
    assert "ill-conditioned" in msg and "above the limit 1e+14" in msg
    assert "not symmetric positive definite" not in msg


def test_indefinite_is_still_not_positive_definite() -> None:
    text = plain(lag="(x_dot**2 - y_dot**2)/2 - 9.81*y")
    with pytest.raises(errors.MassMatrixError) as info:
        derive.loads(text)
    assert type(info.value) is errors.MassMatrixError
    assert "is not symmetric positive definite" in str(info.value) and "smallest eigenvalue -1" in str(info.value)


def test_spd_report_is_scale_invariant() -> None:
    m = np.array([[1.0, 0.5], [0.5, 1.0]])
    d = np.diag([1e-13, 1e12])
    scaled = d @ m @ d
    assert sampling.spd_report(m).verdict == "ok"
    assert sampling.spd_report(scaled).verdict == "ok"
    assert sampling.spd_report(scaled).condition == pytest.approx(sampling.spd_report(m).condition)
    assert sampling.spd_report(np.array([[1.0, 1.0], [1.0, 1.0]])).verdict in (
        "not positive definite",
        "ill-conditioned",
    )
    assert sampling.spd_report(np.array([[np.nan, 0], [0, 1.0]])).verdict == "not finite"


# ---------------------------------------------------------------- non-real constants


@pytest.mark.parametrize(
    "lag, phrase",
    [
        ("m*(x_dot**2 + y_dot**2)/2 - acos(2)*y", "acos(2)"),
        ("m*(x_dot**2 + y_dot**2)/2 - log(-1 - m)*y", "log(-m - 1)"),
        ("m*(x_dot**2 + y_dot**2)/2 - sqrt(m - 2)*y", "sqrt(m - 2)"),
    ],
)
def test_non_real_constants_are_rejected(lag: str, phrase: str) -> None:
    with pytest.raises(errors.NumericRangeError) as info:
        derive.loads(plain(lag=lag))
    msg = str(info.value)
    assert phrase in msg and "not a finite real number at the default parameters" in msg and "lagrangian" in msg


def test_non_real_constant_via_python_api() -> None:
    x, y = sp.symbols("x y")
    xd, yd = sp.symbols("x_dot y_dot")
    with pytest.raises(errors.NumericRangeError, match="acos"):
        ImpactModel("m", [x, y], (xd**2 + yd**2) / 2 - y, guards=[Guard("floor", -y + sp.acos(3))])


def test_expression_non_finite_everywhere() -> None:
    with pytest.raises(errors.NumericRangeError, match="at any of 12 sampled configurations"):
        derive.loads(plain(h="sqrt(-1 - x**2) - y"))


# ---------------------------------------------------------------- accepted, then crashed


def test_guard_divided_by_a_control() -> None:
    text = DISK.replace('h = "x*sin(u) - y*cos(u) + R + v"', 'h = "(x*sin(u) - y*cos(u) + R)/u"')
    with pytest.raises(errors.GuardError, match="not finite at the nominal controls u, v = 0"):
        derive.loads(text)


@pytest.mark.parametrize("name", ["disk\n", "disk\r\n", "disk ", "d" * (MAX_NAME_LENGTH + 1), "d" * 250])
def test_bad_model_names(name: str) -> None:
    text = plain().replace('name = "plain"', f"name = {name!r}".replace("'", '"').replace("\n", "\\n"))
    text = text.replace("\r", "\\r")
    with pytest.raises(errors.NameConflictError):
        derive.loads(text)
    x, y = sp.symbols("x y")
    with pytest.raises(errors.NameConflictError):
        ImpactModel(name, [x, y], sp.Symbol("x_dot") ** 2 / 2 + sp.Symbol("y_dot") ** 2 / 2, guards=[Guard("g", -y)])
    with pytest.raises(errors.NameConflictError):
        ImpactModel("ok", [x, y], sp.Symbol("x_dot") ** 2 / 2 + sp.Symbol("y_dot") ** 2 / 2, guards=[Guard(name, -y)])


def test_name_length_limit_is_inclusive() -> None:
    assert check_identifier("d" * MAX_NAME_LENGTH) is None
    assert "64 characters" in str(check_identifier("d" * (MAX_NAME_LENGTH + 1)))
    assert check_identifier("x\n") is not None


def test_huge_integer_factors_generate_and_compile(tmp_path: Path) -> None:
    h = "1180591620717411303424*x + 18446744073709551616*y - 3*1180591620717411303424"
    m = derive.loads(plain(h=h, lag="(x_dot**2 + y_dot**2)/2 - 9.81*y").replace("[parameters]\nm = 1.0\n", ""))
    files = render(m)  # used to fail in CasADi: TypeError on a Python big integer
    c_text = files["plain.c"].decode()
    assert "18446744073709551616" not in c_text and "1.8446744073709552e+19" in c_text
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        pytest.skip("no C compiler")
    (tmp_path / "plain.c").write_bytes(files["plain.c"])
    (tmp_path / "plain.h").write_bytes(files["plain.h"])
    proc = subprocess.run(
        [cc, "-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-c", "plain.c", "-o", "plain.o"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 0, proc.stderr


def test_printers_print_every_literal_as_a_double() -> None:
    x = sp.Symbol("x", real=True)
    c = CPrinter({x: "q[0]"})
    assert c.doprint(2 * x) == "2.0*q[0]"
    assert c.doprint(x + 1) == "q[0] + 1.0"
    assert c.doprint(sp.Integer(2) ** 64 * x) == "1.8446744073709552e+19*q[0]"
    assert "1.0/3.0" in c.doprint(x / 3)
    assert c.doprint(sp.Rational(1, 2**70) * x).startswith("(8.470329472543003e-22)")
    assert c.doprint(sp.Float(0.1) * x) == "0.1*q[0]"
    assert c.doprint(sp.E * x).startswith("2.718281828459045")
    k = CasadiPrinter({x: "q[0]"})
    assert k.doprint(sp.Integer(2) ** 70 * x) == "1.1805916207174113e+21*q[0]"
    assert k.doprint(2 * x) == "2*q[0]"  # small integers unchanged
    assert k.doprint(sp.sign(x)) == "ca.sign(q[0])"


# ---------------------------------------------------------------- the derive boundary


def test_unexpected_failure_in_validation_becomes_a_derivation_error(monkeypatch: pytest.MonkeyPatch) -> None:
    def boom(mat: np.ndarray, cond_limit: float = 0.0) -> sampling.SPDReport:
        raise np.linalg.LinAlgError("SVD did not converge")

    monkeypatch.setattr(sampling, "spd_report", boom)
    with pytest.raises(errors.DerivationError) as info:
        derive.loads(plain(), source="p.toml")
    err = info.value
    assert err.original == "LinAlgError" and err.part == "key 'lagrangian'"
    assert "p.toml" in str(err) and "model 'plain'" in str(err) and "SVD did not converge" in str(err)


@pytest.mark.parametrize("exc", [TypeError("t"), ZeroDivisionError("z"), OverflowError("o"), RecursionError("r")])
def test_unexpected_failure_in_derive_reset_becomes_a_derivation_error(
    monkeypatch: pytest.MonkeyPatch, exc: BaseException
) -> None:
    m = derive.load("bouncing_disk", fresh=True)  # not derived yet in this process

    def boom(*args: object, **kwargs: object) -> object:
        raise exc

    monkeypatch.setattr(derive.impact, "scaled_solve", boom)
    with pytest.raises(errors.DerivationError) as info:
        derive.impact.resets(m)
    assert info.value.part == "guard 'table'" and info.value.original == type(exc).__name__
    assert "model 'bouncing_disk'" in str(info.value)


def test_model_errors_pass_the_boundary_unchanged(monkeypatch: pytest.MonkeyPatch) -> None:
    m = derive.load("bouncing_disk", fresh=True)  # not derived yet in this process

    def gram_error(*args: object, **kwargs: object) -> object:
        raise errors.ConstraintError("singular", model="bouncing_disk", part="guard 'table'")

    monkeypatch.setattr(derive.impact, "scaled_solve", gram_error)
    with pytest.raises(errors.ConstraintError, match="singular"):
        derive.impact.derive_reset(m, "table")


def test_loader_boundary_for_odd_data() -> None:
    data: dict[str, object] = {
        "name": "odd",
        "coordinates": ["x"],
        "lagrangian": "x_dot**2/2",
        "guards": [{"name": "w", "h": "x - 1"}],
    }
    data["domain"] = {"x": "ab"}  # a string is a Sequence of length 2
    with pytest.raises(errors.SchemaError, match="range of 'x'"):
        derive.loader.from_dict(data)
    with pytest.raises(errors.SchemaError):
        derive.loader.from_dict(["not", "a", "table"])  # type: ignore[arg-type]


HIGH_DEGREE = """
name = "high_degree_guard"
coordinates = ["x", "y"]
lagrangian = "m/2*(x_dot**2 + y_dot**2) - m*g*y"

[parameters]
m = 1.0
g = 9.81

[[guards]]
name = "curve"
h = "y**9 - x - 1"
"""


def test_guard_degree_beyond_root_isolation_falls_back_to_the_numerical_flight() -> None:
    """Degree 18 in t (y**9 under gravity) is beyond MAX_POLY_DEGREE: the model still derives, and
    its flight is the documented numerical (DOP853) flight, not a silently wrong closed form."""
    from derive.polyroots import MAX_POLY_DEGREE
    from derive.specs import model_specs

    assert MAX_POLY_DEGREE < 18
    kinds = {s.name: s.kind for s in model_specs(derive.loads(HIGH_DEGREE))}
    assert kinds["high_degree_guard_flight"] == "rk_flight"
    assert "high_degree_guard_curve_flight" not in kinds


def test_unexpected_failure_in_specs_becomes_a_derivation_error(monkeypatch: pytest.MonkeyPatch) -> None:
    import derive.specs as specs

    def broken(model: ImpactModel) -> object:
        raise ZeroDivisionError("boom")

    monkeypatch.setattr(specs, "eom_spec", broken)
    with pytest.raises(errors.DerivationError, match="ZeroDivisionError: boom") as exc:
        specs.model_specs(derive.load("wedge_billiard", fresh=True))  # (not derived yet)
    assert exc.value.part == "code generation" and exc.value.original == "ZeroDivisionError"


def test_every_reset_evaluator_checks_the_guard() -> None:
    """ResetLaw carries h, so a ResetEvaluator built from the law alone returns DOMAIN off the guard."""
    from derive.evaluate import DOMAIN, OK, ResetEvaluator
    from verify.reference import sample_impacts

    model = derive.load_builtin("bouncing_disk")
    law = derive.impact.derive_reset(model, "table")
    assert law.h == model.guard("table").h
    ev = ResetEvaluator(law, model.parameter_values)
    q, v, u, ud = sample_impacts(model, "table", 1, seed=3)[0]
    assert ev(q, v, u, ud).status == OK
    off = np.array(q, dtype=float) + np.array([0.0, 5.0, 0.0])  # 5 above the table
    res = ev(off, v, u, ud)
    assert res.status == DOMAIN and "not on guard 'table'" in res.message


def test_a_law_is_derived_once_per_model_and_a_failure_is_not_kept(monkeypatch: pytest.MonkeyPatch) -> None:
    """derive_reset keeps the law of each (guard, kind, simplify) on the model object; a failed
    derivation raises again next time and a later success is derived, not remembered as a failure."""
    m = derive.load("bouncing_disk", fresh=True)  # not derived yet in this process
    real = derive.impact.scaled_solve
    monkeypatch.setattr(derive.impact, "scaled_solve", lambda *a, **k: 1 / 0)
    for _ in range(2):
        with pytest.raises(errors.DerivationError):
            derive.impact.derive_reset(m, "table")
    monkeypatch.setattr(derive.impact, "scaled_solve", real)
    law = derive.impact.derive_reset(m, "table")
    assert derive.impact.derive_reset(m, "table") is law
    assert derive.impact.derive_reset(m, "table", "elastic") is not law
    fresh = derive.impact.derive_reset(derive.load("bouncing_disk", fresh=True), "table")
    assert fresh is not law and fresh.qd_plus == law.qd_plus
