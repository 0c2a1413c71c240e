# Two commands on a fresh machine: `make run` and `make test`.
# Each creates .venv and installs the project on first use (idempotent: the stamp
# file is rebuilt only when pyproject.toml changes).
SHELL := /bin/bash
.SHELLFLAGS := -o pipefail -c
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: run test test-all lint bench clean

# First use: one line per step, and pip's own progress (a line per package it collects) —
# about a minute on a fresh machine, never silent.
$(STAMP): pyproject.toml
	@$(PYTHON) -c 'import sys; assert sys.version_info >= (3, 11), "Python >= 3.11 is needed"'
	@test -x $(BIN)/python || { echo "make: creating the virtual environment $(VENV)/ (first use only)"; $(PYTHON) -m venv $(VENV); }
	@echo "make: installing octo-sitl and its dependencies into $(VENV)/ with pip (first use: about a minute)"
	@$(BIN)/python -m pip install --disable-pip-version-check --progress-bar off -e '.[dev]' \
		| { grep -v '^Requirement already satisfied' || true; }
	@echo "make: $(VENV)/ is ready"
	@touch $(STAMP)

run: $(STAMP)
	$(BIN)/sitl run --mode realtime --duration 30 --seed 7 --out runs/latest

# The 15 slowest tests and pytest's warnings summary (on by default) come at the end.
# `make test` is the suite (CI): full-length flights marked `slow` have short versions in it;
# `make test-all` runs those too.
test: $(STAMP)
	$(BIN)/python -m pytest -q --durations=15 -m "not slow"

test-all: $(STAMP)
	$(BIN)/python -m pytest -q --durations=15

lint: $(STAMP)
	$(BIN)/ruff check .

bench: $(STAMP)
	$(BIN)/python benchmarks/bench_session.py

clean:
	rm -rf $(VENV) runs build *.egg-info
