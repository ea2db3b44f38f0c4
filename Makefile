# impactgen: two commands on a fresh machine (python3, venv, a C compiler).
#   make run    set up .venv and run the main job on the built-in models
#   make test   set up .venv and run ruff, mypy and the test suite
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.impactgen-installed

.PHONY: run test lint typecheck unit setup clean bench fuzz regen check-generated docs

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

unit: $(STAMP)
	$(BIN)/pytest -n auto --dist loadfile

test: lint typecheck check-generated unit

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

# The long run of the model fuzzer (tests/test_fuzz.py runs a short one); results in docs/reliability.md.
# Then the property tests with fresh random examples (make test runs them derandomized).
fuzz: $(STAMP)
	$(BIN)/python -m verify.fuzz --cases 6000 --seed 1 --report docs/reliability.md
	IMPACTGEN_HYPOTHESIS_PROFILE=explore IMPACTGEN_HYPOTHESIS_SCALE=10 $(BIN)/pytest -q -p no:cacheprovider tests/test_parser.py tests/test_impact.py tests/test_stability.py

regen: $(STAMP)
	$(BIN)/impactgen regen

check-generated: $(STAMP)
	$(BIN)/impactgen regen --check

# The documentation site (docs/, Sphinx with MyST), warnings as errors; tests/test_docs.py runs the same build.
docs: $(STAMP)
	$(BIN)/sphinx-build -W --keep-going -b html docs build/docs
