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
    """Compiled models (impactgen.compiled) are cached in one temporary directory per run, made by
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
