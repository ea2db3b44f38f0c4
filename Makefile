# impactgen: two commands on a fresh machine (python3, venv, a C compiler).
#   make run    set up .venv and run the main job on the built-in models
#   make test   set up .venv and run ruff, mypy and the test suite (the 20 slowest tests printed last)
#   make test-fast  the same without the tests marked slow (at most 2 minutes on 2 cores)
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.impactgen-installed

.PHONY: run test test-fast lint typecheck unit unit-fast coverage setup clean bench fuzz regen check-generated docs

setup: $(STAMP)

$(STAMP): pyproject.toml constraints.txt
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --disable-pip-version-check -c constraints.txt -e '.[test]'
	@touch $@

run: $(STAMP)
	$(BIN)/impactgen run --verify
	$(BIN)/impactgen reproduce all --out build/run --work build/sweeps --no-progress

lint: $(STAMP)
	$(BIN)/ruff check derive verify impactgen tests benchmarks examples
	$(BIN)/lint-imports --no-cache

typecheck: $(STAMP)
	$(BIN)/mypy

# The committed generated/ is checked once per run, by tests/runtime/test_codegen.py::test_committed_generated_is_current
# (make check-generated is the same check on its own).
unit: $(STAMP)
	$(BIN)/pytest -n auto --dist loadfile --durations=20

unit-fast: $(STAMP)
	$(BIN)/pytest -n auto --dist loadfile --durations=20 -m "not slow"

test: lint typecheck unit

test-fast: lint typecheck unit-fast

# Line and branch coverage of derive, impactgen and verify over the whole suite (docs/contributing.md).
coverage: $(STAMP)
	$(BIN)/pytest -n auto --dist loadfile --cov --cov-branch --cov-report=term --cov-report=json:build/coverage.json

clean:
	rm -rf $(VENV) build *.egg-info .mypy_cache .pytest_cache .ruff_cache

bench: $(STAMP)
	$(BIN)/python -m pip install --quiet --disable-pip-version-check -c constraints.txt -e '.[bench]'
	$(BIN)/python benchmarks/reset_size.py
	$(BIN)/python benchmarks/codegen_bench.py
	$(BIN)/python benchmarks/python_loop_bench.py
	$(BIN)/python benchmarks/stability_bench.py
	$(BIN)/python benchmarks/controllability_bench.py
	$(BIN)/python benchmarks/chain_bench.py
	$(BIN)/python benchmarks/forward_bench.py --sizes 3,4,5,7
	$(BIN)/python benchmarks/symengine_bench.py
	$(BIN)/python benchmarks/walker_bench.py

# The long run of the model fuzzer (tests/verify/test_fuzz.py runs a short one); results in docs/reliability.md.
# Then the property tests with fresh random examples (make test runs them derandomized).
fuzz: $(STAMP)
	$(BIN)/python -m verify.fuzz --cases 6000 --seed 1 --report docs/reliability.md
	IMPACTGEN_HYPOTHESIS_PROFILE=explore IMPACTGEN_HYPOTHESIS_SCALE=10 $(BIN)/pytest -q -p no:cacheprovider tests/derive/test_parser.py tests/derive/test_impact.py tests/derive/test_stability.py

regen: $(STAMP)
	$(BIN)/impactgen regen

check-generated: $(STAMP)
	$(BIN)/impactgen regen --check

# The documentation site (docs/, Sphinx with MyST), warnings as errors; tests/project/test_docs.py runs the same build.
docs: $(STAMP)
	$(BIN)/sphinx-build -W --keep-going -b html docs build/docs
