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
