"""Model files and the Python API: built-in models, equivalence, the bad-model catalogue."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

import pytest
import sympy as sp

import derive
from derive import errors
from derive.expr import real_symbol
from derive.model import Guard, ImpactModel, Symmetry
from derive.zoo import free_disk
from tests.paths import TESTS

BAD = TESTS / "bad_models"

# The model file of the foundation issue, verbatim: it must load exactly as written.
ISSUE_DISK = """name = "bouncing_disk"
coordinates = ["x", "y", "theta"]
controls = ["u", "v"]          # guard controls: functions of time chosen by the user
lagrangian = "m/2*(x_dot**2 + y_dot**2) + I/2*theta_dot**2 - m*g*y"

[parameters]                   # name = default value; this order is the parameter vector's order
m = 1.0
R = 0.1
I = 0.005
g = 9.81

[[guards]]
name = "table"
h = "x*sin(u) - y*cos(u) + R + v"   # the impact happens when h reaches 0 from h < 0

[[guards.constraints]]              # optional: constraint 1-forms on the guard (coefficients of dx, dy, dtheta)
x = "cos(u)"
y = "sin(u)"
theta = "R"

[[symmetries]]                      # optional: infinitesimal generator of a symmetry group action
name = "rotation"
generator = { theta = "1" }
"""


def S(name: str) -> sp.Symbol:
    return real_symbol(name)


def test_builtin_names() -> None:
    assert derive.builtin_names() == [
        "bouncing_disk",
        "compass_gait",
        "disk_on_parabola",
        "disk_on_parabola_vertical",
        "rimless_wheel",
        "vibrating_table",
        "wedge_billiard",
    ]


def test_issue_file_is_the_builtin_disk(tmp_path: Path) -> None:
    packaged = Path(derive.__file__).parent / "models" / "bouncing_disk.toml"
    assert packaged.read_text() == ISSUE_DISK
    f = tmp_path / "disk.toml"
    f.write_text(ISSUE_DISK)
    from_file = derive.load(str(f))
    assert from_file.hash == derive.load_builtin("bouncing_disk").hash


def test_disk_loads_as_written() -> None:
    m = derive.load("bouncing_disk")
    x, y, th, u, v = (S(n) for n in ["x", "y", "theta", "u", "v"])
    mass, r, inertia, g = (S(n) for n in ["m", "R", "I", "g"])
    assert m.coordinates == (x, y, th)
    assert m.velocities == (S("x_dot"), S("y_dot"), S("theta_dot"))
    assert m.controls == (u, v)
    assert m.control_rates == (S("u_dot"), S("v_dot"))
    assert m.parameters == (mass, r, inertia, g)
    assert m.parameter_values == [1.0, 0.1, 0.005, 9.81]
    (table,) = m.guards
    assert table.name == "table"
    assert sp.expand(table.h - (x * sp.sin(u) - y * sp.cos(u) + r + v)) == 0
    assert table.constraints == sp.ImmutableMatrix([[sp.cos(u), sp.sin(u), r]])
    assert table.dh == sp.ImmutableMatrix([[sp.sin(u), -sp.cos(u), 0]])
    assert table.dh_du == sp.ImmutableMatrix([[x * sp.cos(u) + y * sp.sin(u), 1]])
    assert [s.name for s in m.symmetries] == ["rotation"]
    assert m.warnings == []
    # I is the moment of inertia, a real symbol, not the imaginary unit.
    assert inertia in m.lagrangian.free_symbols and not m.lagrangian.has(sp.I)


def test_parabola_and_wedge_as_specified() -> None:
    p = derive.load("disk_on_parabola_vertical")
    x, r, kappa = S("x"), S("R"), S("kappa")
    assert [s.name for s in p.parameters] == ["m", "R", "I", "g", "kappa"]
    assert p.defaults[kappa] == 1.0
    assert p.controls == ()
    (surface,) = p.guards
    assert surface.name == "surface"
    root = sp.sqrt(1 + 4 * kappa**2 * x**2)
    assert sp.simplify(surface.constraints - sp.ImmutableMatrix([[1 / root, 2 * kappa * x / root, r]])) == sp.zeros(
        1, 3
    )
    w = derive.load("wedge_billiard")
    assert [g.name for g in w.guards] == ["right", "left"]
    assert [c.name for c in w.controls] == ["mu_r", "mu_l"]
    assert w.defaults[S("theta")] == pytest.approx(0.7853981633974483, abs=0)


def test_python_api_equals_toml() -> None:
    x, y, th, u, v = sp.symbols("x y theta u v")  # no assumptions: re-keyed by name
    xd, yd, thd = sp.symbols("x_dot y_dot theta_dot")
    m, r, inertia, g = sp.symbols("m R I g")
    api = ImpactModel(
        name="bouncing_disk",
        coordinates=[x, y, th],
        controls=[u, v],
        lagrangian=m / 2 * (xd**2 + yd**2) + inertia / 2 * thd**2 - m * g * y,
        parameters={m: 1.0, r: 0.1, inertia: 0.005, g: 9.81},
        guards=[
            Guard("table", x * sp.sin(u) - y * sp.cos(u) + r + v, constraints=({x: sp.cos(u), y: sp.sin(u), th: r},))
        ],
        symmetries=[Symmetry("rotation", {th: 1})],
    )
    toml = derive.load_builtin("bouncing_disk")
    assert api.canonical() == toml.canonical()
    assert api.hash == toml.hash
    assert api.mechanics.mass_matrix == toml.mechanics.mass_matrix
    # String names work too.
    api2 = ImpactModel(
        "bouncing_disk",
        ["x", "y", "theta"],
        api.lagrangian,
        {"m": 1.0, "R": 0.1, "I": 0.005, "g": 9.81},
        ["u", "v"],
        [Guard("table", toml.guards[0].h, ({"x": sp.cos(u), "y": sp.sin(u), "theta": r},))],
        [Symmetry("rotation", {"theta": 1})],
    )
    assert api2.hash == toml.hash


def test_hash_changes_with_the_model() -> None:
    a = derive.load_builtin("bouncing_disk")
    b = derive.loads(ISSUE_DISK.replace("R = 0.1", "R = 0.2"))
    assert a.hash != b.hash


def test_zoo_free_disk_builds() -> None:
    d = free_disk()
    assert d.mechanics.accelerations == sp.ImmutableMatrix([0, -S("g"), 0])


def _cases() -> list[Path]:
    return sorted(BAD.glob("*.toml"))


def _expectation(path: Path) -> tuple[str, str]:
    first = path.read_text().splitlines()[0]
    match = re.match(r"# expect: (\w+) \| (.+)$", first)
    assert match, f"{path.name} lacks an '# expect: Class | phrase' header"
    return match.group(1), match.group(2)


def test_catalogue_covers_every_rejection_class() -> None:
    classes = {_expectation(p)[0] for p in _cases()}
    required = {
        "LinearVelocityTermError",
        "VelocityDependentPotentialError",
        "NonQuadraticKineticError",
        "MassMatrixError",
        "GuardError",
        "ConstraintError",
        "NameConflictError",
        "SchemaError",
        "ModelFileError",
        "UnknownNameError",
        "UnsafeExpressionError",
        "ExpressionLimitError",
        "SymmetryError",
    }
    assert required <= classes


@pytest.mark.parametrize("path", _cases(), ids=lambda p: p.stem)
def test_bad_model_rejected(path: Path) -> None:
    cls_name, phrase = _expectation(path)
    cls = getattr(errors, cls_name)
    with pytest.raises(errors.ModelError) as info:
        derive.load(str(path))
    assert type(info.value) is cls, f"{path.name}: got {type(info.value).__name__}: {info.value}"
    msg = str(info.value)
    assert phrase in msg
    assert str(path) in msg  # the file is named
    if cls_name not in ("ModelFileError",):
        assert "model '" in msg  # and the model


def test_hostile_injection_creates_nothing(tmp_path: Path) -> None:
    target = tmp_path / "x"
    text = f"""name = "evil"
coordinates = ["x"]
lagrangian = "__import__('os').system('touch {target}')"
[[guards]]
name = "wall"
h = "x - 1"
"""
    f = tmp_path / "evil.toml"
    f.write_text(text)
    with pytest.raises(errors.UnsafeExpressionError, match="__import__"):
        derive.load(str(f))
    assert not target.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["evil.toml"]


def test_non_invariant_symmetry_is_a_warning() -> None:
    text = (Path(derive.__file__).parent / "models" / "disk_on_parabola_vertical.toml").read_text()
    text += '\n[[symmetries]]\nname = "shift"\ngenerator = { x = "1" }\n'
    m = derive.loads(text, source="shifted.toml")
    assert m.invariance["shift"] == {"lagrangian": True, "surface": False}
    assert m.invariance["rotation"] == {"lagrangian": True, "surface": True}
    assert any("symmetry 'shift' does not leave guard 'surface' invariant" in w for w in m.warnings)
    text2 = text.replace('generator = { x = "1" }', 'generator = { y = "1" }')
    m2 = derive.loads(text2)
    assert m2.invariance["shift"]["lagrangian"] is False
    assert any("does not leave the Lagrangian invariant" in w for w in m2.warnings)


def test_unknown_model_and_missing_file() -> None:
    with pytest.raises(errors.ModelFileError, match="no built-in model or file named 'nope'; built-in models are"):
        derive.load("nope")
    with pytest.raises(errors.ModelFileError, match="unknown built-in model"):
        derive.load_builtin("nope")
    with pytest.raises(errors.ModelFileError, match="no built-in model or file named 'missing.toml'"):
        derive.load("missing.toml")


def test_directory_and_binary_files(tmp_path: Path) -> None:
    with pytest.raises(errors.ModelFileError, match="is not a file"):
        derive.load(str(tmp_path))
    f = tmp_path / "bin.toml"
    f.write_bytes(b"\xff\xfe\x00name")
    with pytest.raises(errors.ModelFileError, match="not UTF-8"):
        derive.load(str(f))
    big = tmp_path / "big.toml"
    big.write_text("# " + "x" * 300_000)
    with pytest.raises(errors.ModelFileError, match="the limit is"):
        derive.load(str(big))


def test_api_rejections() -> None:
    x = sp.Symbol("x")
    f = sp.Function("f")
    guard = [Guard("wall", x - 1)]
    with pytest.raises(errors.UnknownNameError, match="unknown name 'k'"):
        ImpactModel("m", [x], sp.Symbol("x_dot") ** 2 / 2 - sp.Symbol("k") * x, guards=guard)
    with pytest.raises(errors.SchemaError, match="undefined functions"):
        ImpactModel("m", [x], sp.Symbol("x_dot") ** 2 / 2 - f(x), guards=guard)
    with pytest.raises(errors.SchemaError, match="at least one guard"):
        ImpactModel("m", [x], sp.Symbol("x_dot") ** 2 / 2)
    with pytest.raises(errors.SchemaError, match="expected a derive.Guard"):
        ImpactModel("m", [x], sp.Symbol("x_dot") ** 2 / 2, guards=["wall"])  # type: ignore[list-item]
    with pytest.raises(errors.NameConflictError, match="prefixes generated C symbols"):
        ImpactModel("my model", [x], sp.Symbol("x_dot") ** 2 / 2, guards=guard)
    with pytest.raises(errors.SchemaError, match="not a finite real expression"):
        ImpactModel("m", [x], sp.Symbol("x_dot") ** 2 / 2 + sp.I * x, guards=guard)


def test_loaded_toml_is_plain_data() -> None:
    # Every built-in file is plain TOML data that tomllib reads; the loader adds nothing.
    for name in derive.builtin_names():
        text = (Path(derive.__file__).parent / "models" / f"{name}.toml").read_text()
        data = tomllib.loads(text)
        assert data["name"] == name
