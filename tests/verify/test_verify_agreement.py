"""The committed report's agreement section is current (issue 5): generated/verification/report.json's
agreement rows equal a fresh run of every generated function of the report's models (the built-in ones
and verify/models/chain2_wall.toml) against its independent references, up to the error digits (which
may differ between machines; every check must still pass). Its claims: tests/verify/test_verify.py."""

from __future__ import annotations

import json

import pytest

from tests.paths import ROOT
from verify import report as vr
from verify.agreement_numerical import capped

#: slow (make test only): the agreement of every generated function, about 55 s
pytestmark = pytest.mark.slow

COMMITTED = ROOT / "generated" / "verification"
#: States per function in the fresh run (the committed report: 1000).
STATES = 10


def test_committed_agreement_is_current() -> None:
    committed = json.loads((COMMITTED / "report.json").read_text())
    # The committed report was made at 1000 states per function (impactgen verify); the fresh run
    # here uses 10 (the suite's time budget: most of its cost is per model, generating, compiling
    # and sampling, not per state): the same functions, backends and verdicts.  The rows that
    # compare numerical flights with SciPy run at most verify.agreement_numerical's
    # NUMERICAL_STATES (JACOBIAN_STATES) states in the committed report.
    fresh = vr.agreement(vr.report_models(), n_states=STATES)
    assert all(a.ok for a in fresh), [a.as_dict() for a in fresh if not a.ok]
    key = [(a["model"], a["function"], tuple(a["backends"]), a["passed"]) for a in committed["agreement"]]
    assert key == [(a.model, a.function, tuple(a.backends), a.ok) for a in fresh]
    assert any(capped(a["backends"]) for a in committed["agreement"])  # a numerically integrated model
    assert all(a["states"] >= 1000 for a in committed["agreement"] if a["states"] and not capped(a["backends"]))
    assert all(a.states >= STATES for a in fresh if a.states and not capped(a.backends))
