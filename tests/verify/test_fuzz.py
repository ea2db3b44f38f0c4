"""The seeded model fuzzer (verify.fuzz): a short run must find no crash and no hang.

The long run is ``make fuzz`` (results in docs/reliability.md).  The classifier
itself is tested too: a non-ModelError is a crash, a worker that does not answer
is a hang, and case generation is deterministic in the seed.
"""

from __future__ import annotations

import time

import pytest

from verify import fuzz

#: Cases of the short run; about 13 s on 2 cores (make fuzz runs 6000).
CASES = 70


@pytest.mark.slow
def test_short_fuzz_run_has_no_crash_and_no_hang() -> None:
    run = fuzz.fuzz(CASES, seed=2026, timeout=60.0, jobs=2, render_every=30)
    assert len(run.outcomes) == CASES
    assert {o.status for o in run.outcomes} <= {"accepted", "rejected", "crash", "hang"}
    assert run.failures == [], fuzz.summary(run)
    # The mutations reach every stage: some models are accepted, many are rejected for different reasons.
    assert run.count("accepted") >= 8  # (9 at this seed since the corpus gained the curved-surface models)
    assert len({o.kind for o in run.outcomes if o.status == "rejected"}) >= 6


def test_cases_are_deterministic_in_the_seed() -> None:
    files = fuzz.corpus()
    a = [fuzz.make_case(i, 5, files, 10) for i in range(40)]
    b = [fuzz.make_case(i, 5, files, 10) for i in range(40)]
    c = [fuzz.make_case(i, 6, files, 10) for i in range(40)]
    assert a == b
    assert a != c
    assert any(x.text is not None for x in a) and any(x.data is not None for x in a)


def test_a_non_model_error_is_classified_as_a_crash(monkeypatch: pytest.MonkeyPatch) -> None:
    import derive.impact

    def boom(model: object) -> object:
        raise ValueError("not a ModelError")

    monkeypatch.setattr(derive.impact, "resets", boom)
    base, text = next((b, t) for b, t in fuzz.corpus() if b.endswith("wedge_billiard.toml"))
    out = fuzz.run_case(fuzz.Case(0, base, (), text=text), timeout=30.0)
    assert (out.status, out.kind, out.stage) == ("crash", "ValueError", "resets")
    assert "test_fuzz.py" in out.where


def test_a_worker_that_does_not_answer_is_a_hang(monkeypatch: pytest.MonkeyPatch) -> None:
    def sleepy(case: fuzz.Case, timeout: float) -> fuzz.Outcome:
        time.sleep(60)
        return fuzz.Outcome("accepted")

    monkeypatch.setattr(fuzz, "run_case", sleepy)
    t0 = time.monotonic()
    run = fuzz.fuzz(2, seed=1, timeout=1.0, jobs=2)
    assert [o.status for o in run.outcomes] == ["hang", "hang"]
    assert time.monotonic() - t0 < 20
    assert "hang" in fuzz.markdown(run, "cmd") and "Crashes and hangs" in fuzz.markdown(run, "cmd")
