"""benchmarks/symengine_bench.py: SymEngine's and SymPy's results agree on a small chain (no timing)."""

from __future__ import annotations

import sys
import time

import pytest
import sympy as sp

from tests.paths import ROOT

pytest.importorskip("symengine")

sys.path.insert(0, str(ROOT / "benchmarks"))
import symengine_bench as sb

import derive
from derive.impact import derive_reset
from derive.zoo import chain_wall_toml


@pytest.fixture(scope="module")
def chain() -> dict:
    model = derive.loads(chain_wall_toml(3))
    mech = model.mechanics
    return {
        "model": model,
        "q": list(model.coordinates),
        "qd": list(model.velocities),
        "mass": list(mech.mass_matrix),
        "forcing": list(mech.forcing),
        "reset": list(derive_reset(model, "wall").qd_plus),
        "points": sb.random_points([*model.coordinates, *model.velocities, *model.parameters]),
    }


def _agree(a: list[sp.Expr], b: list[sp.Expr], points: list) -> bool:
    return sb.agree(lambda p: sb.evaluate(a, p), lambda p: sb.evaluate(b, p), points)


def test_mass_matrix_agrees(chain: dict) -> None:
    ref = sb.sympy_mass(chain["model"].lagrangian, chain["qd"])
    got, conversion = sb.symengine_mass(chain["model"].lagrangian, chain["qd"])
    assert conversion >= 0
    assert _agree(ref, got, chain["points"])
    assert _agree(chain["mass"], got, chain["points"])
    # The model's symbols come back (with their assumptions), not bare namesakes.
    assert set().union(*(e.free_symbols for e in got)) <= set(chain["model"].lagrangian.free_symbols)


def test_forcing_agrees(chain: dict) -> None:
    ref = sb.sympy_forcing(chain["q"], chain["qd"], chain["mass"], chain["model"].mechanics.potential)
    got, _ = sb.symengine_forcing(chain["q"], chain["qd"], chain["mass"], chain["model"].mechanics.potential)
    assert _agree(ref, got, chain["points"])
    assert _agree(chain["forcing"], got, chain["points"])


def test_cse_agrees(chain: dict) -> None:
    exprs = [*chain["mass"], *chain["forcing"], *chain["reset"]]
    points = chain["points"]
    ref = sb.sympy_cse(exprs)
    got, _ = sb.symengine_cse(exprs)
    assert sb.agree(lambda p: sb.evaluate(exprs, p), lambda p: sb.evaluate_code(got, p), points)
    assert sb.agree(lambda p: sb.evaluate_code(ref, p), lambda p: sb.evaluate_code(got, p), points)


def test_reset_jacobians_agree(chain: dict) -> None:
    reset, wrt, points = chain["reset"], [*chain["qd"], *chain["q"]], chain["points"]
    ref = sb.sympy_jacobian(reset, wrt)
    got, _ = sb.symengine_jacobian(reset, wrt)
    assert _agree(ref, got, points)
    code, _ = sb.symengine_jacobian_code(reset, wrt)
    fwd = sb.forward_code(reset, wrt)
    assert sb.agree(lambda p: sb.evaluate(ref, p), lambda p: sb.evaluate_code(code, p), points)
    assert sb.agree(lambda p: sb.evaluate(ref, p), lambda p: sb.evaluate_code(fwd, p), points)
    walked = sb.forward_code_dag_walk(reset, wrt)
    assert sp.Basic.__dict__["free_symbols"] is not sb._DAG_FREE_SYMBOLS  # the patch is undone
    assert sb.agree(lambda p: sb.evaluate(ref, p), lambda p: sb.evaluate_code(walked, p), points)
    with sb.mpmath.workdps(sb.DIGITS):
        assert all(sb.close(sb.evaluate(ref, p), sb.fd_jacobian(reset, wrt, p)) for p in points)


def test_agreement_check_catches_a_difference(chain: dict) -> None:
    mass = chain["mass"]
    wrong = [mass[0] * (1 + sp.Rational(1, 10**9)), *mass[1:]]
    assert not _agree(mass, wrong, chain["points"])


def test_verdict_is_computed_from_the_numbers() -> None:
    fast = sb.Cell(1.0, 3)
    slow = sb.Cell(4.0, 3)
    pays = [sb.Row(n, "mass", slow, fast, True, 60.0) for n in (3, 5)]
    assert sb.verdict(pays).startswith("SymEngine pays: 4.0×")
    loses = [sb.Row(n, "cse", fast, slow, True, 60.0) for n in (3, 5)]
    assert sb.verdict(loses).startswith("does not pay: SymPy's time / SymEngine's = 0.25×")
    timed_out = [sb.Row(5, "jacobian", sb.Cell(None, 1), fast, True, 60.0)]
    assert ">60.0×" in sb.verdict(timed_out)
    assert "disagree" in sb.verdict([sb.Row(3, "mass", slow, fast, False, 60.0)])


def test_forked_run_reports_values_and_is_abandoned_at_the_limit(chain: dict) -> None:
    points = chain["points"]
    out = sb.run_once(lambda: sb.symengine_mass(chain["model"].lagrangian, chain["qd"]), True, points, 60.0)
    assert out is not None and out["seconds"] >= out["conversion"] >= 0
    assert len(out["values"]) == len(points) and out["ops"] > 0
    t0 = time.perf_counter()
    assert sb.run_once(lambda: time.sleep(30), False, None, 0.5) is None
    assert time.perf_counter() - t0 < 10
