# hftpc-bench developer targets. `make install` creates .venv with every extra.
PY ?= python3
VENV ?= .venv
BIN := $(VENV)/bin

.PHONY: install test lint bench report regress clean

install:
	$(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q -e '.[dev,distributed]'

test:
	$(BIN)/python -m pytest -q

lint:
	$(BIN)/ruff check hftpc_bench tests benchmarks

bench:
	$(BIN)/python -m benchmarks.run --out results/bench

report:
	$(BIN)/python -m benchmarks.report_all --out results/reports

regress:
	$(BIN)/hftpc-bench regress

clean:
	rm -rf build dist *.egg-info .pytest_cache .ruff_cache
