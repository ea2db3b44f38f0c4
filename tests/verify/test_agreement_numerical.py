"""The agreement report's rows for numerically integrated models (issue 15, section 5):
verify.agreement.check_model on the double pendulum against a wall (chain2_wall) gives a passing
row to every generated function, the numerical ones (the DOP853 flight, the impact map, its
Jacobians, batches and sequence, CasADi's CVODES flow) against SciPy's solve_ivp and central
differences; a C or CasADi result perturbed by 1e-6 (a Jacobian entry by 1e-4, against the 1e-6
relative threshold of differences) fails its row and only its row.  The dense eom solve (the 4-link
pendulum) against mpmath, a model with a control (the wall's position), ``impactgen verify FILE``
on a numerical model, and the report's extra model.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import derive
from derive.zoo import double_pendulum_wall, n_link_pendulum
from impactgen.cli import main
from impactgen.runtime import codegen
from impactgen.runtime.cbuild import CLibrary, CResult, ImpactMap, ImpactResult, compiler
from tests.paths import TESTS
from verify import agreement_numerical as num
from verify import report as vr
from verify.agreement import check_model
from verify.agreement_core import TOL, TOL_CVODES, TOL_FD, TOL_SCIPY, Agreement, casadi_module

MODELS = TESTS / "models"
STATES = 3

pytestmark = pytest.mark.skipif(compiler() is None, reason="no C compiler")

#: The numerical functions of chain2_wall (a dense M, 2 coordinates: impact map and CasADi flow).
NUMERICAL = {
    "chain2_wall_flight": {"c vs scipy-dop853-events": TOL_SCIPY},
    "chain2_wall_impact": {
        "c (target -1) vs scipy+reset": TOL_SCIPY,
        "c (target = guard reached) vs scipy+reset": TOL_SCIPY,
    },
    "chain2_wall_impact_batch": {"c vs scipy+reset": TOL_SCIPY},
    "chain2_wall_impact_jac": {
        "c vs scipy+reset": TOL_SCIPY,
        "c vs central differences of scipy+reset": TOL_FD,
        "c vs central differences of c": TOL_FD,
    },
    "chain2_wall_impact_jac_batch": {"c vs scipy+reset": TOL_SCIPY, "c vs central differences of scipy+reset": TOL_FD},
    "chain2_wall_impact_sequence": {"c vs chained scipy+reset": TOL_SCIPY, "c vs central differences of c": TOL_FD},
    "chain2_wall_flow": {"casadi vs scipy-dop853": TOL_CVODES},
}


def _build(model: derive.ImpactModel, tmp: Path) -> tuple[Path, CLibrary]:
    from verify.agreement_core import compiled

    d = tmp / model.name
    codegen.write_atomic(codegen.render(model), d)
    return d, compiled(d)


@pytest.fixture(scope="module")
def chain2(tmp_path_factory: pytest.TempPathFactory) -> tuple[derive.ImpactModel, Path, CLibrary]:
    model = derive.load(MODELS / "chain2_wall.toml")
    d, lib = _build(model, tmp_path_factory.mktemp("chain2"))
    return model, d, lib


def _rows(chain2: tuple[derive.ImpactModel, Path, CLibrary], lib: Any = None) -> dict[str, Agreement]:
    model, d, clean = chain2
    rows = check_model(model, d, lib if lib is not None else clean, n_states=STATES)
    assert len({r.function for r in rows}) == len(rows), "a function has two rows"
    return {r.function: r for r in rows}


@pytest.fixture(scope="module")
def rows(chain2: tuple[derive.ImpactModel, Path, CLibrary]) -> dict[str, Agreement]:
    return _rows(chain2)


def test_every_function_has_a_passing_row(chain2: tuple, rows: dict[str, Agreement]) -> None:
    """A row per emitted function (NAME_tolerances is compared bit for bit elsewhere) and per function
    of the impact map and the CasADi flow, each with its backend pairs and thresholds, every state
    compared and every error finite and within its threshold."""
    model, d, _ = chain2
    emitted = {s.name for s in codegen.emitted_specs(model)} - {"chain2_wall_tolerances"}
    manifest = json.loads((d / "manifest.json").read_text())
    flight = next(f for f in manifest["functions"] if f["kind"] == "rk_flight")
    assert flight["impact_map"] and "chain2_wall_flow" in casadi_module(d, model.name).functions()
    assert set(rows) == emitted | set(NUMERICAL)
    for name, limits in NUMERICAL.items():
        row = rows[name]
        assert row.limits == limits, name
        assert set(row.errors) == set(limits), name
        assert row.ok and row.max_rel_error is not None, (name, row.errors)
        # at most STATES (a start whose second impact is near grazing is left out of the sequence)
        assert STATES - 1 <= row.states <= STATES, (name, row.states)
        assert row.as_dict()["passed"] and num.capped(row.backends)
    # (a contact to lift-off compares at most verify.agreement_contact.CONTACT_STATES SciPy flights)
    assert all(
        r.ok and r.states == STATES for n, r in rows.items() if n not in NUMERICAL and not num.capped(r.backends)
    )
    assert all(r.ok for r in rows.values())
    assert rows["chain2_wall_eom"].limits == {"c vs mpmath": TOL, "casadi vs mpmath": TOL}  # closed-form M^-1 F


def test_errors_are_far_below_the_thresholds(rows: dict[str, Agreement]) -> None:
    """The measured errors leave room: the C flight and impact map agree with SciPy to 1e-10 and the
    Jacobians with differences to 1e-7, so a threshold crossing is a regression, not noise."""
    for name, limits in NUMERICAL.items():
        for key, err in rows[name].errors.items():
            assert err <= limits[key] / 10, (name, key, err)


def _corrupt_library(lib: CLibrary, name: str, output: str, delta: float) -> Any:
    """The library, with one output of one function shifted by ``delta`` (its first entry)."""

    class Corrupt:
        def __getattr__(self, attr: str) -> Any:
            return getattr(lib, attr)

        def call(self, fn: str, *args: Any, **kw: Any) -> CResult:
            r = lib.call(fn, *args, **kw)
            if fn == name and r.status == 0:
                r.outputs[output][0] += delta
            return r

    return Corrupt()


def _failed(rows: dict[str, Agreement]) -> dict[str, list[str]]:
    return {n: [k for k, e in r.errors.items() if e > r.limits[k]] for n, r in rows.items() if not r.ok}


@pytest.fixture
def perturbed_map(monkeypatch: pytest.MonkeyPatch) -> Iterator[Callable[[Callable[[ImpactResult, bool], None]], None]]:
    """Patch ImpactMap (single and batch calls) with a function that edits each OK result."""

    def install(edit: Callable[[ImpactResult, bool], None]) -> None:
        call, batch = ImpactMap.__call__, ImpactMap.batch

        def patched_call(self: ImpactMap, *args: Any, **kw: Any) -> ImpactResult:
            r = call(self, *args, **kw)
            if r.status == 0:
                edit(r, bool(kw.get("jacobian", False)))
            return r

        def patched_batch(self: ImpactMap, *args: Any, **kw: Any) -> list[ImpactResult]:
            out = batch(self, *args, **kw)
            for r in out:
                if r.status == 0:
                    edit(r, bool(kw.get("jacobian", False)))
            return out

        monkeypatch.setattr(ImpactMap, "__call__", patched_call)
        monkeypatch.setattr(ImpactMap, "batch", patched_batch)

    yield install


def test_a_perturbed_impact_map_fails_its_rows(chain2: tuple, perturbed_map: Callable) -> None:
    """z_next[0] of the value map (NAME_impact and its batch) shifted by 1e-6, and one entry of J_z
    (d q1_next / d q2) of NAME_impact_jac and its batch shifted by 1e-4 (about 1e-5 of |J|, ten times
    the differences' threshold): the value rows fail against SciPy + the reset, the Jacobian rows
    against both differences (of SciPy and of the shifted value map, whose differences the constant
    shift leaves unchanged), and the Jacobian rows' values and the sequence still pass."""

    def edit(r: ImpactResult, jacobian: bool) -> None:
        if jacobian:
            assert r.J_z is not None
            r.J_z[0, 1] += 1e-4
        else:
            r.z[0] += 1e-6

    perturbed_map(edit)
    assert _failed(_rows(chain2)) == {
        "chain2_wall_impact": ["c (target -1) vs scipy+reset", "c (target = guard reached) vs scipy+reset"],
        "chain2_wall_impact_batch": ["c vs scipy+reset"],
        "chain2_wall_impact_jac": ["c vs central differences of scipy+reset", "c vs central differences of c"],
        "chain2_wall_impact_jac_batch": ["c vs central differences of scipy+reset"],
    }


def test_a_perturbed_c_flight_and_casadi_flow_fail_their_rows(chain2: tuple, monkeypatch: pytest.MonkeyPatch) -> None:
    """t_hit of the C flight and CasADi's z(T)[0] shifted by 1e-6: the two rows fail (1e-6 against
    1e-9 and 1e-7) and no other; the flight's error is the shift (relative)."""
    import verify.agreement as agreement

    real = agreement.casadi_module

    class Module:
        def __init__(self, mod: Any) -> None:
            self.mod = mod

        def functions(self) -> dict[str, Any]:
            fns = dict(self.mod.functions())
            flow = fns["chain2_wall_flow"]
            fns["chain2_wall_flow"] = lambda *a: np.array(flow(*a), dtype=float).ravel() + np.eye(4)[0] * 1e-6
            return fns

    monkeypatch.setattr(agreement, "casadi_module", lambda d, name: Module(real(d, name)))
    rows = _rows(chain2, _corrupt_library(chain2[2], "chain2_wall_flight", "t_hit", 1e-6))
    assert _failed(rows) == {
        "chain2_wall_flight": ["c vs scipy-dop853-events"],
        "chain2_wall_flow": ["casadi vs scipy-dop853"],
    }
    # the shift over the row's scale max(1, max|(t, q1, qd1)|), a few rad/s
    assert 1e-7 < rows["chain2_wall_flight"].errors["c vs scipy-dop853-events"] <= 1e-6 + 1e-10


def test_dense_eom_solve_against_mpmath(tmp_path: Path) -> None:
    """The 4-link pendulum's NAME_eom (kind solve: Cholesky in C, ca.solve in CasADi) against mpmath's
    LU solve of M(q) q_ddot = F at 30 digits; its C output shifted by 1e-6 fails the row."""
    model = n_link_pendulum(4)
    spec = next(s for s in codegen.emitted_specs(model) if s.name == "pendulum_4_eom")
    assert spec.kind == "solve"
    d, lib = _build(model, tmp_path)
    cas = casadi_module(d, model.name).functions()
    p = np.array(model.parameter_values)
    row = num.check_solve(model, spec, lib, cas, 40, p, np.random.default_rng(1))
    assert row.states == 40 and row.ok and set(row.errors) == {"c vs mpmath", "casadi vs mpmath"}
    assert max(row.errors.values()) < TOL / 100
    corrupt = _corrupt_library(lib, "pendulum_4_eom", "qdd", 1e-6)
    bad = num.check_solve(model, spec, corrupt, cas, 40, p, np.random.default_rng(1))
    assert not bad.ok and bad.errors["c vs mpmath"] > 1e-7 and bad.errors["casadi vs mpmath"] < TOL


def test_a_model_with_a_control(tmp_path: Path) -> None:
    """The double pendulum against a wall at x = w (a control): every numerical row passes, the
    Jacobian rows comparing J_u and g_t's control column too."""
    model = double_pendulum_wall()
    d, lib = _build(model, tmp_path)
    rows = {r.function: r for r in check_model(model, d, lib, n_states=2)}
    names = [f"double_pendulum_wall{n.removeprefix('chain2_wall')}" for n in NUMERICAL]
    assert all(rows[n].ok and rows[n].states >= 1 for n in names), {n: rows[n].errors for n in names}
    assert ImpactMap(lib).nu == 1  # so that the rows above compared J_u (columns u, ud) and d t / d u


def test_cli_verify_on_a_numerical_model_file(tmp_path: Path) -> None:
    """``impactgen verify FILE`` on a numerically integrated model reports the numerical rows."""
    out = tmp_path / "v"
    assert main(["verify", str(MODELS / "chain2_wall.toml"), "--states", "2", "--out", str(out)]) == 0
    data = json.loads((out / "report.json").read_text())
    by_name = {a["function"]: a for a in data["agreement"]}
    assert set(NUMERICAL) <= set(by_name)
    for name in NUMERICAL:
        assert by_name[name]["passed"] and by_name[name]["states"] >= 1
        assert by_name[name]["pairs"].keys() == NUMERICAL[name].keys()
    assert data["thresholds"]["scipy_reference"] == TOL_SCIPY
    assert "scipy-dop853-events" in (out / "REPORT.md").read_text()


def test_the_report_adds_a_numerical_model() -> None:
    """The committed report covers chain2_wall from verify/models/, a copy of the corpus file (not a
    built-in), whose flight is numerical."""
    extra = [Path(m) for m in vr.EXTRA_MODELS]
    assert vr.report_models() == [*derive.builtin_names(), *map(str, extra)]
    assert [m.name for m in extra] == ["chain2_wall.toml"]
    assert extra[0].read_text() == (MODELS / "chain2_wall.toml").read_text()
    assert "chain2_wall" not in derive.builtin_names()
    model = derive.load(str(extra[0]))
    assert any(s.kind == "rk_flight" for s in codegen.emitted_specs(model))


def test_starts_are_post_impact_and_inside_the_other_guards() -> None:
    """The starts of the numerical rows: on the guard they left (h ~ 0), moving away, inside the
    others, their reference flight short and clearly crossing."""
    model = derive.load(MODELS / "cart_pendulum_wall.toml")  # two walls
    p = np.array(model.parameter_values)
    ref = num.ScipyReference(model, p)
    starts = num.post_impact_starts(model, ref, 6, 3, np.random.default_rng(0))
    assert len(starts) == 6
    on = [min(range(2), key=lambda k: abs(ref.h(k, s.z, s.u))) for s in starts]
    assert {0, 1} <= set(on)  # drawn on each wall in turn
    for s, k in zip(starts, on, strict=True):
        assert abs(ref.h(k, s.z, s.u)) < 1e-12 and ref.rate(k, s.z, s.u) < 0
        assert ref.h(1 - k, s.z, s.u) < 0
        assert ref.well_conditioned(s.hit, s.u)
