# Two commands do everything on a fresh machine: `make demo` and `make test`.
SHELL := /bin/bash
VENV := .venv
export AMENT_PREFIX_PATH := $(CURDIR)/$(VENV)
export PATH := $(CURDIR)/$(VENV)/bin:$(PATH)

.PHONY: setup demo test test-all lint clean

setup:
	@bash scripts/setup_env.sh

demo: setup
	$(VENV)/bin/motion-synth demo --out out/demo

test: setup
	$(VENV)/bin/python -m pytest -q $(PYTEST_ARGS)

test-all: setup
	$(VENV)/bin/python -m pytest -q --run-slow $(PYTEST_ARGS)

lint: setup
	$(VENV)/bin/ruff check .

clean:
	rm -rf $(VENV) build install log out .pytest_cache
