# tau_haptics_ros: every target sets itself up. On first use `make` creates .venv with the
# pinned versions of requirements.txt and installs this package into it, editable.
#
# Why editable (`pip install -e . --no-deps`): the code and tests then run from this checkout,
# so edits need no re-install, and tau_haptics_ros.resources finds urdf/ and config/ in the
# checkout (a plain `pip install .` would copy them to .venv/share/tau_haptics_ros/, which
# resources also finds, but would go stale on every edit until the next re-install).
#
#   make demo          the model summary, then the paper's experiment over ROS 2 for both
#                      controllers (bags and Figure 3 in out/)
#   make test          pytest over test/, with DDS confined to this machine and this run
#   make mutants       mutation testing of the core modules with the offline tests (mutmut,
#                      outside CI; an hour or more on 2 cores), then the kill rate
#   make clean         remove .venv and every build product
#
# Variables: PYTHON (interpreter for the venv; default python3.11, else python3),
#            PYTEST_ARGS (extra pytest arguments, e.g. PYTEST_ARGS='-k build -x').

SHELL := /bin/bash
.DEFAULT_GOAL := test

VENV := .venv
VENV_PY := $(VENV)/bin/python
STAMP := $(VENV)/.tau_haptics_ros-installed
MUTANTS_STAMP := $(VENV)/.tau_haptics_ros-mutmut
MUTANTS_JOBS ?= $(shell nproc 2>/dev/null || echo 2)
PYTHON ?= $(shell command -v python3.11 2>/dev/null || command -v python3 2>/dev/null)
PIP_VERSION := 26.3
PYTEST_ARGS ?=

# DDS isolation for tests: discovery on loopback only, and a domain of this run's own
# (derived from the shell's pid; 100..199 lies inside the valid range 0..232).
TEST_ENV = ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST ROS_STATIC_PEERS= \
           ROS_DOMAIN_ID=$$(( $$$$ % 100 + 100 ))

.PHONY: venv native test demo mutants clean

venv: $(STAMP) native

$(VENV_PY):
	@if [ -z "$(PYTHON)" ]; then echo "error: neither python3.11 nor python3 found" >&2; exit 1; fi
	@echo "==> [1/4] creating $(VENV) with $(PYTHON) ($$($(PYTHON) --version 2>&1))"
	@$(PYTHON) -c 'import sys; sys.exit(sys.version_info[:2] != (3, 11))' || \
	  echo "warning: ROS 2 Jazzy wheels on PyPI are built for Python 3.11 only;" \
	       "install python3.11 or run 'make PYTHON=/path/to/python3.11'" >&2
	$(PYTHON) -m venv $(VENV)
	@echo "==> [2/4] upgrading pip to $(PIP_VERSION)"
	$(VENV_PY) -m pip install --quiet --upgrade pip==$(PIP_VERSION)

$(STAMP): requirements.txt setup.py setup.cfg package.xml | $(VENV_PY)
	@echo "==> [3/4] installing the pinned requirements.txt into $(VENV)" \
	      "(first time: ~190 packages, about a minute on a fast link)"
	$(VENV_PY) -m pip install --progress-bar off -r requirements.txt
	@echo "==> [4/4] installing tau_haptics_ros into $(VENV) (editable, no dependencies)"
	$(VENV_PY) -m pip install --quiet --no-deps --no-build-isolation -e .
	@touch $(STAMP)
	@echo "==> $(VENV) is ready"

# The simulator's C++ hot path (tau_haptics_ros/_physics.cpp; about 3 minutes of g++ on 2
# cores), against the headers of the pinned pin, cmeel-eigen and pybind11 wheels, and the
# PIDs' law, the loop's state test, the encoders and the DAC (tau_haptics_ros/_laws.cpp,
# seconds). NATIVE=0 skips them: the simulator, the loop and the PIDs then run their Python
# paths (the same results, slower offline: README, Benchmarks).
NATIVE ?= 1

native: $(STAMP)
ifeq ($(NATIVE),1)
	@echo "==> building the native modules (tau_haptics_ros/_physics.cpp, ~3 min the first time; _laws.cpp)"
	$(VENV_PY) -m tau_haptics_ros.build_native
endif

test: $(STAMP) native
	@export $(TEST_ENV); \
	  echo "==> running tests (ROS_DOMAIN_ID=$$ROS_DOMAIN_ID," \
	       "ROS_AUTOMATIC_DISCOVERY_RANGE=$$ROS_AUTOMATIC_DISCOVERY_RANGE)"; \
	  TAU_HAPTICS_NATIVE=$(NATIVE) $(VENV_PY) -m pytest -q test $(PYTEST_ARGS) && \
	  if [ "$(NATIVE)" = 1 ]; then \
	    echo "==> the Python paths: the offline tests again with TAU_HAPTICS_NATIVE=0"; \
	    TAU_HAPTICS_NATIVE=0 $(VENV_PY) -m pytest -q -m "not ros" test $(PYTEST_ARGS); \
	  fi

demo: $(STAMP) native
	@echo "==> python -m tau_haptics_ros model"
	@$(VENV_PY) -m tau_haptics_ros model
	@export $(TEST_ENV); \
	  echo "==> python -m tau_haptics_ros experiment --ros --sensing both (ROS_DOMAIN_ID=$$ROS_DOMAIN_ID)"; \
	  $(VENV_PY) -m tau_haptics_ros experiment --ros --sensing both --out out

$(MUTANTS_STAMP): requirements-mutants.txt | $(STAMP)
	$(VENV_PY) -m pip install --progress-bar off -r requirements-mutants.txt
	@touch $(MUTANTS_STAMP)

# A fresh run each time (mutants/ is rebuilt): mutmut's cache would keep the verdicts of
# mutants whose tests changed since. The report lists every survivor by module.
mutants: $(STAMP) $(MUTANTS_STAMP)
	rm -rf mutants
	@export $(TEST_ENV); $(VENV)/bin/mutmut run --max-children $(MUTANTS_JOBS) \
	  > mutants.log 2>&1 || { tail -n 40 mutants.log; exit 1; }
	@$(VENV)/bin/mutmut export-cicd-stats > /dev/null
	@$(VENV_PY) test/mutants_report.py

clean:
	rm -f tau_haptics_ros/_physics*.so tau_haptics_ros/_physics*.partial
	rm -f tau_haptics_ros/_laws*.so tau_haptics_ros/_laws*.partial
	rm -rf $(VENV) build install log out .pytest_cache *.egg-info mutants mutants.log
	find . -name __pycache__ -type d -prune -exec rm -rf {} +
