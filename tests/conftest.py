"""Test-suite settings.

Hypothesis runs derandomized in ``make test`` (profile ``ci``), so that a clean
clone's suite is reproducible; ``make fuzz`` runs the same property tests with
fresh random examples (profile ``explore``) and, through
``IMPACTGEN_HYPOTHESIS_SCALE`` (tests/examples.py), ten times as many, where a new
counterexample is a finding to fix, not a flaky CI run.
"""

from __future__ import annotations

import os

from hypothesis import settings

settings.register_profile("ci", derandomize=True, print_blob=True)
settings.register_profile("explore", derandomize=False, print_blob=True)
settings.load_profile(os.environ.get("IMPACTGEN_HYPOTHESIS_PROFILE", "ci"))


_OWN_CACHE: list[str] = []


def pytest_configure(config: object) -> None:
    """Compiled models (impactgen.runtime.compiled) are cached in one temporary directory per run, made by
    the controlling process and inherited by the xdist workers, so test modules and workers share
    them; never the user's ~/.cache.  Removed at the end of the run."""
    import tempfile

    if "PYTEST_XDIST_WORKER" in os.environ:
        return  # inherits the controller's IMPACTGEN_CACHE
    _OWN_CACHE.append(tempfile.mkdtemp(prefix="impactgen-test-cache-"))
    os.environ["IMPACTGEN_CACHE"] = _OWN_CACHE[0]


def pytest_unconfigure(config: object) -> None:
    import shutil

    for d in _OWN_CACHE:
        shutil.rmtree(d, ignore_errors=True)


#: The slowest modules (their setups take minutes: the corpus's CLI runs, the papers' claims),
#: scheduled first.  pytest-xdist's ``--dist loadfile`` hands whole modules to the workers in
#: collection order, so a slow module collected last (test_verify.py) kept one worker busy while
#: the other sat idle; with these first, the short modules fill in around them.
SLOW_FIRST = (
    "test_corpus.py",
    "test_verify.py",
    "test_verify_agreement.py",
    "test_fuzz.py",
    "test_rk_impact.py",
    "test_parameters_hypothesis.py",
    "test_rk_flight.py",
)


def pytest_collection_modifyitems(session: object, config: object, items: list) -> None:
    def rank(item: object) -> int:
        name = os.path.basename(str(getattr(item, "fspath", "")))
        return SLOW_FIRST.index(name) if name in SLOW_FIRST else len(SLOW_FIRST)

    items.sort(key=rank)  # stable: each module keeps its own order
