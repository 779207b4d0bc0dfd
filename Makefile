# Two commands do everything on a fresh machine: `make demo` and `make test`.
SHELL := /bin/bash
VENV := .venv
export AMENT_PREFIX_PATH := $(CURDIR)/$(VENV)
export PATH := $(CURDIR)/$(VENV)/bin:$(PATH)

.PHONY: setup demo test test-colcon test-slow test-all lint clean

setup:
	@bash scripts/setup_env.sh

demo: setup
	$(VENV)/bin/motion-synth demo --out out/demo

# pytest's exit code passes through; 5 (no test collected) is a failure too, said plainly.
test: setup
	@$(VENV)/bin/python -m pytest -q $(PYTEST_ARGS) || { rc=$$?; \
	  [ $$rc -eq 5 ] && echo "make test: pytest collected no tests (exit 5)" >&2; exit $$rc; }

# The default suite through colcon (build --symlink-install, test, test-result) in a scratch workspace.
test-colcon: setup
	@PYTEST_ARGS='$(PYTEST_ARGS)' bash scripts/colcon_test.sh

# Only the slow suites (the default model retrained from scratch and compared: ~20 min on 2 cores).
test-slow: setup
	$(VENV)/bin/python -m pytest -q --run-slow -m slow $(PYTEST_ARGS)

test-all: setup
	$(VENV)/bin/python -m pytest -q --run-slow $(PYTEST_ARGS)

lint: setup
	$(VENV)/bin/ruff check .

clean:
	rm -rf $(VENV) build install log out .pytest_cache
