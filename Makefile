# VPG-ROS: `make demo` runs the node graph in the simulated cell, `make test` runs the tests.
# Both set up what they need first (idempotent: a second run skips the set-up in seconds).
VENV := .venv
PY := $(VENV)/bin/python

.PHONY: setup demo test test-fast clean
setup:
	@bash scripts/setup.sh

demo: setup
	$(VENV)/bin/vpg demo

test: setup
	$(PY) -m pytest tests

test-fast: setup
	$(PY) -m pytest tests -m "not slow"

clean:
	rm -rf build .venv
