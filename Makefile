# hftpc-bench developer targets. `make install` creates .venv with every extra.
PY ?= python3
VENV ?= .venv
BIN := $(VENV)/bin

.PHONY: install test test-quick lint bench bench-summary report regress clean

install:
	$(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q -e '.[dev,distributed]'

test:
	$(BIN)/python -m pytest -q -n auto

test-quick:
	$(BIN)/python -m pytest -q -m "not slow"

lint:
	$(BIN)/ruff check hftpc_bench tests benchmarks

# writes only git-ignored files (results/bench/latest/)
bench:
	$(BIN)/python -m benchmarks.run --out results/bench/latest

# regenerates the committed summary results/bench/report.md on purpose
bench-summary:
	$(BIN)/python -m benchmarks.run --out results/bench

report:
	$(BIN)/python -m benchmarks.report_all --out results/reports

regress:
	$(BIN)/hftpc-bench regress

clean:
	rm -rf build dist *.egg-info .pytest_cache .ruff_cache
