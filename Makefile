# Quick start: `make demo` (the main job) and `make test` (the whole test suite).
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV ?= .venv
BIN := $(VENV)/bin
# Test processes (pytest-xdist, idle ones take queued tests from busy ones): one per core by
# default, `make test TEST_WORKERS=1` for one.
TEST_WORKERS ?= auto
# What pytest runs (default: every test under tests/).
TESTS ?=
# `make test-newer`: the suite on the second interpreter CI tests (a CPython 3.13+ that
# scripts/newer_python.sh finds or builds), in its own environment, on what covers the install,
# training, evaluation and the CLI; the cluster, kill and harness tests run on the first one.
NEWER_VENV ?= .venv-newer
NEWER_TESTS ?= tests/algos tests/cli tests/data tests/envs tests/evaluate tests/expert \
	tests/nets tests/policy tests/training tests/test_losses.py tests/test_devices.py \
	tests/test_embedded.py tests/end_to_end/test_readme.py tests/end_to_end/test_newcomer.py \
	tests/end_to_end/test_guard_rails.py tests/end_to_end/test_gpu_check.py tests/api

.PHONY: demo test test-newer lint clean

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
	$(BIN)/python -c 'from poil.provenance import package_versions as v; print("testing on", v())'
	$(BIN)/python -m pytest -q -n $(TEST_WORKERS) --dist worksteal $(TESTS)

test-newer:
	python=$$(scripts/newer_python.sh) && \
	  $(MAKE) test PYTHON="$$python" VENV=$(NEWER_VENV) TESTS="$(NEWER_TESTS)"

lint: $(VENV)/.installed-test
	$(BIN)/ruff check src tests benchmarks scripts analysis
	$(BIN)/ruff format --check src tests benchmarks scripts analysis

clean:
	rm -rf $(VENV) $(NEWER_VENV) runs/demo
