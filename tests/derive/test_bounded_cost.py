"""Every input has a bounded cost (issue 11, item 3).

Each hostile-but-short input of the issue runs in a subprocess through load and
the reset derivation (and the function specs); it must answer (success or a
``derive.errors.ModelError``) before a generous hard timeout.  Nothing is
asserted about speed beyond "did not hang".  The budget mechanism itself
(derive.budget) is tested directly.
"""

from __future__ import annotations

import json
import subprocess
import sys
import threading
import time

import pytest

from derive import budget as budget_mod
from derive.budget import budget, step_error
from derive.errors import BudgetExceededError, ModelError
from tests.paths import ROOT

DISK = (ROOT / "derive" / "models" / "bouncing_disk.toml").read_text()
PARABOLA = (ROOT / "derive" / "models" / "disk_on_parabola_vertical.toml").read_text()
#: Hard bound per subprocess (imports included); the inputs answer in about a second.
HARD_TIMEOUT = 90

TANH9 = "tanh(" * 9 + "x" + ")" * 9 + " - y"
TANH4_SQRT = "tanh(" * 4 + "1/sqrt(1 + 4*kappa**2*x**2)" + ")" * 4
EXP20 = "exp(" * 20 + "x" + ")" * 20
EXP10 = "exp(" * 10 + "x" + ")" * 10

CASES = {
    "tanh9_guard": DISK.replace('h = "x*sin(u) - y*cos(u) + R + v"', f'h = "{TANH9}"'),
    "tanh4_guard": DISK.replace('h = "x*sin(u) - y*cos(u) + R + v"', 'h = "tanh(tanh(tanh(tanh(x)))) - y"'),
    "tanh4_constraint": PARABOLA.replace('x = "1/sqrt(1 + 4*kappa**2*x**2)"', f'x = "{TANH4_SQRT}"'),
    "exp20_generator": DISK.replace('generator = { theta = "1" }', f'generator = {{ theta = "{EXP20}" }}'),
    "exp10_generator": DISK.replace('generator = { theta = "1" }', f'generator = {{ theta = "{EXP10}" }}'),
    "denormal_constraint": DISK.replace('theta = "R"', 'theta = "5e-324*R"'),
    "tanh_constraint": PARABOLA.replace(
        'y = "2*kappa*x/sqrt(1 + 4*kappa**2*x**2)"', 'y = "tanh(2*kappa*x/sqrt(1 + 4*kappa**2*x**2))"'
    ),
}

RUNNER = """
import json, sys, time
import derive, derive.impact, derive.specs
from derive.errors import ModelError
text = sys.stdin.read()
t0 = time.monotonic()
stage = "load"
try:
    m = derive.loads(text, source="case.toml")
    stage = "resets"
    derive.impact.resets(m)
    stage = "specs"
    derive.specs.model_specs(m)
    out = {"status": "accepted"}
except ModelError as exc:
    out = {"status": "rejected", "class": type(exc).__name__, "message": str(exc)}
out["stage"] = stage
out["seconds"] = time.monotonic() - t0
print(json.dumps(out))
"""


def _run(text: str) -> dict[str, object]:
    proc = subprocess.run(
        [sys.executable, "-c", RUNNER],
        input=text,
        capture_output=True,
        text=True,
        timeout=HARD_TIMEOUT,
        cwd=ROOT,
    )
    assert proc.returncode == 0, f"crashed (not a ModelError):\n{proc.stderr[-3000:]}"
    result: dict[str, object] = json.loads(proc.stdout.strip().splitlines()[-1])
    return result


@pytest.mark.parametrize("name", sorted(CASES))
def test_input_answers_without_hanging(name: str) -> None:
    result = _run(CASES[name])
    assert result["status"] in ("accepted", "rejected")
    if result["status"] == "rejected":
        # A clean rejection names the model and the part.
        assert "model 'bouncing_disk'" in str(result["message"]) or "model 'disk_on_parabola_vertical'" in str(result["message"])


def test_specific_answers() -> None:
    # The fixes are at the source, not just the budget: each case gets its specific answer.
    tanh9 = _run(CASES["tanh9_guard"])
    assert tanh9["class"] == "ExpressionLimitError" and "hyperbolic functions" in str(tanh9["message"])
    assert _run(CASES["tanh4_guard"])["status"] == "accepted"
    assert _run(CASES["tanh_constraint"])["status"] == "accepted"
    den = _run(CASES["denormal_constraint"])
    assert den["class"] == "ExpressionLimitError" and "5e-324" in str(den["message"])
    assert "guards[0].constraints[0].theta" in str(den["message"])
    exp20 = _run(CASES["exp20_generator"])
    assert exp20["class"] == "ExpressionLimitError" and "nest deeper than" in str(exp20["message"])
    exp10 = _run(CASES["exp10_generator"])
    assert exp10["class"] == "NumericRangeError" and "symmetry 'rotation'" in str(exp10["message"])


def _spin(seconds: float) -> None:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        pass


def _err(seconds: float) -> ModelError:
    return step_error(seconds, model="m", part="guard 'g'", what="validating h = x")


def test_budget_raises_a_model_error_naming_the_part() -> None:
    t0 = time.monotonic()
    with pytest.raises(BudgetExceededError) as info:
        with budget(0.2, _err):
            _spin(5.0)
    assert time.monotonic() - t0 < 3.0
    msg = str(info.value)
    assert "model 'm'" in msg and "guard 'g'" in msg and "validating h = x exceeded the 0.2 s budget" in msg


def test_budget_not_swallowed_by_except_exception() -> None:
    # SymPy catches Exception in places; the expiry is a BaseException and gets through.
    with pytest.raises(BudgetExceededError):
        with budget(0.2, _err):
            try:
                _spin(5.0)
            except Exception:
                pytest.fail("the budget expiry was caught as an Exception")


def test_nested_budgets_inner_never_extends_outer() -> None:
    def outer_err(seconds: float) -> ModelError:
        return BudgetExceededError("outer", part="outer")

    t0 = time.monotonic()
    with pytest.raises(BudgetExceededError) as info:
        with budget(0.3, outer_err):
            with budget(10.0, _err):
                _spin(5.0)
    assert info.value.part == "outer"
    assert time.monotonic() - t0 < 3.0
    # An inner budget that ends first is reported as the inner one; the outer keeps running.
    with budget(5.0, outer_err):
        with pytest.raises(BudgetExceededError) as inner:
            with budget(0.2, _err):
                _spin(5.0)
        assert inner.value.part == "guard 'g'"
        _spin(0.3)  # the outer budget is restored, not cancelled or fired early


def test_budget_is_a_no_op_off_the_main_thread() -> None:
    result: list[str] = []

    def body() -> None:
        assert not budget_mod.available()
        with budget(0.05, _err):
            _spin(0.2)
        result.append("finished")

    th = threading.Thread(target=body)
    th.start()
    th.join(10)
    assert result == ["finished"]


def test_budget_restores_the_previous_handler_and_timer() -> None:
    import signal

    before = signal.getsignal(signal.SIGALRM)
    with budget(1.0, _err):
        pass
    assert signal.getsignal(signal.SIGALRM) == before
    assert signal.getitimer(signal.ITIMER_REAL) == (0.0, 0.0)


def test_a_foreign_alarm_survives_a_budget() -> None:
    import signal

    fired: list[float] = []

    def on_alarm(signum: int, frame: object) -> None:
        fired.append(time.monotonic())

    old = signal.signal(signal.SIGALRM, on_alarm)
    try:
        t0 = time.monotonic()
        signal.setitimer(signal.ITIMER_REAL, 0.3)
        with budget(5.0, _err):
            _spin(0.1)  # the budget ends first: the foreign alarm is re-armed
        _spin(0.6)
        assert len(fired) == 1 and 0.2 < fired[0] - t0 < 1.0
        signal.setitimer(signal.ITIMER_REAL, 0.2)
        with budget(5.0, _err):
            _spin(0.6)  # the foreign alarm fires inside the budget, through its own handler
        assert len(fired) == 2
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


def test_builtin_laws_do_not_depend_on_the_candidate_time_limit(monkeypatch: pytest.MonkeyPatch) -> None:
    """The one time limit that can change a derived form (derive.impact.TIDY_CANDIDATE_SECONDS)
    never decides a built-in law: with the limit raised twentyfold every law is the same
    expression.  (The compass gait's heel law once had a 5.0 s trigsimp at the 5 s limit, and
    generated/ depended on the machine that regenerated it.)"""
    from derive import impact
    from derive.loader import load_builtin
    from derive.schema import builtin_names

    models = [load_builtin(n) for n in builtin_names()]
    default = {(m.name, g.name): impact.derive_reset(m, g.name).qd_plus for m in models for g in m.guards}
    monkeypatch.setattr(impact, "TIDY_CANDIDATE_SECONDS", 20 * impact.TIDY_CANDIDATE_SECONDS)
    for m in [load_builtin(n) for n in builtin_names()]:  # fresh objects: derive_reset keeps one law per model object
        for g in m.guards:
            assert impact.derive_reset(m, g.name).qd_plus == default[(m.name, g.name)], (m.name, g.name)
