# fish_twin — every target creates/updates the project virtualenv first.
#   make demo   start the twin, tune, apply, print the result
#   make test   the whole test suite (+ ruff, mypy)
#   make bench  benchmarks (speed, memory), figures printed and saved under bench/results/
SHELL := /bin/bash
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.fish_twin-installed
PYTEST_ARGS ?=

.PHONY: install demo test lint typecheck bench bench-model bench-graph bench-bags bench-faults bench-calibrate clean

install: $(STAMP)

# If rclpy is importable already (a sourced ROS 2 installation), the venv sees the system
# packages and the ROS 2 wheels are not installed; otherwise the Kilted wheels come from PyPI.
$(STAMP): pyproject.toml
	@set -e; \
	if $(PYTHON) -c "import rclpy" >/dev/null 2>&1; then \
	  echo "rclpy found (sourced ROS 2): using it, skipping the ROS 2 wheels"; \
	  $(PYTHON) -m venv --system-site-packages $(VENV); extras="dev"; \
	else \
	  $(PYTHON) -m venv $(VENV); extras="dev,ros"; \
	fi; \
	$(BIN)/python -m pip install --quiet --disable-pip-version-check -e ".[$$extras]" 2>&1 \
	  | grep -v "^WARNING: Location" || true; \
	$(BIN)/python -c "import fish_twin, rclpy, numpy, scipy, rosbags" ; \
	touch $(STAMP)

demo: install
	$(BIN)/python -m fish_twin.runtime.demo

test: install
	$(BIN)/python -m pytest $(PYTEST_ARGS)
	$(BIN)/ruff check src test bench launch_scripts
	$(BIN)/mypy

lint: install
	$(BIN)/ruff check src test bench launch_scripts

typecheck: install
	$(BIN)/mypy

bench: bench-model bench-graph bench-bags bench-faults bench-calibrate

bench-model: install
	@mkdir -p bench/results
	$(BIN)/python bench/bench_model.py --json bench/results/model.json

bench-graph: install
	@mkdir -p bench/results
	$(BIN)/python bench/bench_graph.py --json bench/results/graph.json

bench-bags: install
	@mkdir -p bench/results
	$(BIN)/python bench/bench_bags.py --json bench/results/bags.json

bench-faults: install
	@mkdir -p bench/results
	$(BIN)/python bench/bench_faults.py --json bench/results/faults.json

bench-calibrate: install
	@mkdir -p bench/results
	$(BIN)/python bench/bench_calibrate.py --json bench/results/calibrate.json

clean:
	rm -rf $(VENV) out bench/results .pytest_cache .mypy_cache .ruff_cache
