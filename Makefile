# Each user-facing target sets up the project's virtual environment (.venv) itself.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test lint typecheck test-vcan bench bench-smoke clean

PY_OK := import sys; sys.exit(sys.version_info < (3, 11))

$(STAMP): pyproject.toml
	@$(PYTHON) -c '$(PY_OK)' 2>/dev/null || { echo "make: this project needs Python >= 3.11;" \
	  "'$(PYTHON)' is $$($(PYTHON) -V 2>&1 || echo missing): give one, e.g. make PYTHON=python3.11" >&2; \
	  exit 1; }
	@if test -x $(BIN)/python && ! $(BIN)/python -c '$(PY_OK)' 2>/dev/null; then \
	  echo "make: $(VENV) was made with $$($(BIN)/python -V 2>&1): rebuilding it" >&2; \
	  rm -rf $(VENV); fi
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

## demo: a 1->2 upshift, TCU and plant in one process on python-can's virtual bus
demo: $(STAMP)
	$(BIN)/tcu demo

## test: lint, type check and the test suite (vcan tests skip where there is no vcan0)
test: lint typecheck
	$(BIN)/python -m pytest -q

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

typecheck: $(STAMP)
	$(BIN)/mypy

## test-vcan: the vcan0 suite inside a QEMU guest with a real Linux CAN stack
test-vcan: $(STAMP)
	bash deploy/vm/test-vcan.sh

## bench: the benchmark suite, table to stdout and .cache/bench.json (under 5 min on 2 cores)
bench: $(STAMP)
	mkdir -p .cache
	$(BIN)/python -m benchmarks --json .cache/bench.json

## bench-smoke: the same suite in a few seconds (checks it runs; never fails on a timing)
bench-smoke: $(STAMP)
	mkdir -p .cache
	$(BIN)/python -m benchmarks --quick --json .cache/bench-smoke.json

clean:
	rm -rf $(VENV) .cache .pytest_cache .mypy_cache .ruff_cache
