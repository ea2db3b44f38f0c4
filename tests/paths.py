"""Where things are, for every test module: the checkout (ROOT) and the test data beside this file
(tests/models, tests/bad_models, tests/controllers, tests/c), whatever package a test module is in."""

from __future__ import annotations

from pathlib import Path

#: This folder (tests/): the data folders and the helper modules live here.
TESTS = Path(__file__).resolve().parent
#: The checkout.
ROOT = TESTS.parent
#: The test corpus of model files (tests/verify/test_corpus.py's table), and the malformed ones.
MODELS = TESTS / "models"
BAD_MODELS = TESTS / "bad_models"
