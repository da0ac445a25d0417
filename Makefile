# Quick start: `make demo` (the main job) and `make test` (the whole test suite).
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
BIN := $(VENV)/bin
# Test processes (pytest-xdist, idle ones take queued tests from busy ones): one per core by
# default, `make test TEST_WORKERS=1` for one.
TEST_WORKERS ?= auto

.PHONY: demo test lint clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --upgrade pip

$(VENV)/.installed: pyproject.toml | $(BIN)/python
	$(BIN)/pip install -e ".[video]"
	touch $@

$(VENV)/.installed-test: pyproject.toml | $(BIN)/python
	$(BIN)/pip install -e ".[test]"
	touch $@ $(VENV)/.installed

demo: $(VENV)/.installed
	$(BIN)/python -m poil.demo

test: $(VENV)/.installed-test
	$(BIN)/ruff check src tests benchmarks scripts analysis
	$(BIN)/ruff format --check src tests benchmarks scripts analysis
	$(BIN)/lint-imports
	$(BIN)/python -m pytest -q -n $(TEST_WORKERS) --dist worksteal

lint: $(VENV)/.installed-test
	$(BIN)/ruff check src tests benchmarks scripts analysis
	$(BIN)/ruff format --check src tests benchmarks scripts analysis

clean:
	rm -rf $(VENV) runs/demo
