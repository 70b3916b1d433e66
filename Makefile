# The two commands a user needs: `make demo` (set up, then the main job) and `make test`.
SHELL := /bin/bash
VENV  ?= .venv
# LEROBOT=0.6.1 pins that LeRobot release in $(VENV) (default: the newest the plugin supports, 0.7.x); CI runs the
# default suite on both (.ci/run), e.g. make test VENV=.venv-lerobot06 LEROBOT=0.6.1.
LEROBOT ?=
BIN   := $(VENV)/bin
STAMP := $(VENV)/.installed
export MUJOCO_GL ?= egl
export PYOPENGL_PLATFORM ?= egl

.PHONY: setup demo test test-slow lint bench clean

# scripts/find_python.sh finds a Python >= 3.12 itself ($PYTHON, python3.12/3.13/3.14 on PATH, or pyenv's).
# The stamp is written only after a complete install, so an interrupted setup is redone. pip byte-compiles what it
# installs (~2 min on 2 cores): with PYTHONDONTWRITEBYTECODE set, as here, nothing else ever writes a .pyc, and every
# fresh interpreter the tests start would compile torch and LeRobot from source (the default suite took 2x longer).
$(STAMP): pyproject.toml
	@py=$$(scripts/find_python.sh) || exit 1; \
	echo "using $$py ($$($$py --version))"; \
	[ -x $(BIN)/python ] || $$py -m venv $(VENV)
	$(BIN)/python -m pip install -q -U pip
	$(BIN)/python -m pip install -q -e '.[test]' $(if $(LEROBOT),'lerobot==$(LEROBOT)')
	touch $(STAMP)

setup: $(STAMP)

demo: setup
	$(BIN)/python -m lerobot_vgdp.cli.demo

# Two pytest-xdist workers: most tests wait on one single-threaded subprocess (a fresh interpreter importing torch
# and LeRobot), so two at once nearly halve the wall time; tests/conftest.py gives each worker its share of the cores.
# loadgroup: the tests of simulated hardware share one worker, and the slow tests go by file (tests/conftest.py).
test: setup
	$(BIN)/python -m pytest -q -n 2 --dist loadgroup

test-slow: setup
	$(BIN)/python -m pytest -q -m slow -n 2 --dist loadgroup --durations=12

lint: setup
	$(BIN)/ruff check src tests benchmarks examples scripts

bench: setup
	$(BIN)/python benchmarks/preprocess.py
	$(BIN)/python benchmarks/policy_speed.py
	$(BIN)/python benchmarks/sim_speed.py

clean:
	rm -rf $(VENV) outputs
