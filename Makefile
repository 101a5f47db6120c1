# Volley cell: set-up, build, test, demo, benchmarks.
#   make demo   set everything up on first use, then run the cell and print what happened
#   make test   set everything up on first use, then run every test (.ci/run calls this)
#   make check  lint and format (ruff), types of the pure libraries (mypy) and the
#               package rules of DESIGN.md §3 (checks/)
#   make unit   the library tests of every package without the slow ones
#   make bench  benchmarks under bench/ (figures as ratios, JSON under bench/results/)
# Set-up is idempotent: the venv is rebuilt only when requirements change, the workspace
# only when a file under ros_ws/src changes.

SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
STAMPS := .stamps
WS := ros_ws
SRC_FILES := $(shell find $(WS)/src -type f -not -path '*/__pycache__/*' -not -name '*.pyc' 2>/dev/null)

# DDS traffic stays on loopback for everything this Makefile starts (DESIGN.md §2).
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST
export PYTHONUNBUFFERED := 1
export RCUTILS_COLORIZED_OUTPUT := 0
# Demo and benchmarks get a domain of their own unless the caller chose one.
export ROS_DOMAIN_ID ?= $(shell echo $$(( 100 + $$$$ % 100 )))

ENV := source $(VENV)/bin/activate && source $(WS)/install/setup.bash

.PHONY: setup venv debs build check test unit integration demo bench clean

setup: build

venv: $(STAMPS)/venv
$(STAMPS)/venv: requirements.txt constraints.txt
	@mkdir -p $(STAMPS)
	@test -x $(VENV)/bin/python || $(PYTHON) -m venv $(VENV)
	$(VENV)/bin/python -m pip install --quiet -r requirements.txt -c constraints.txt
	@touch $@

# Debian packages for offscreen OpenGL (volley render: MUJOCO_GL=egl with Mesa's llvmpipe),
# installed only when `dpkg -s` says they are missing (sudo only when not root).
DEB_PACKAGES := libegl1 libegl-mesa0 libgl1-mesa-dri libopengl0
debs: $(STAMPS)/debs
$(STAMPS)/debs:
	@mkdir -p $(STAMPS)
	@missing=$$(for p in $(DEB_PACKAGES); do dpkg -s $$p 2>/dev/null | grep -q '^Status: install ok installed' || echo $$p; done); \
	if [ -n "$$missing" ]; then \
	  echo "installing Debian packages:" $$missing; \
	  sudo=$$([ "$$(id -u)" = 0 ] || echo sudo); \
	  $$sudo apt-get update -qq && $$sudo env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends $$missing; \
	fi
	@touch $@

build: $(STAMPS)/build
$(STAMPS)/build: $(STAMPS)/venv $(SRC_FILES) | $(STAMPS)/debs
	@echo "colcon build of $(WS) ..."
	cd $(WS) && flock ../$(STAMPS)/build.lock bash -c 'set -o pipefail; source ../$(VENV)/bin/activate && \
	  colcon --log-base log build --base-paths src --build-base build --install-base install \
	    2>&1 | tail -n 4'
	@printf '#!/usr/bin/env bash\n# The volley command (DESIGN.md §2), with the workspace sourced.\nhere=$$(cd "$$(dirname "$$(readlink -f "$$0")")/../.." && pwd)\nsource "$$here/$(WS)/install/setup.bash"\nexport ROS_AUTOMATIC_DISCOVERY_RANGE=$${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}\nexec "$$here/$(VENV)/bin/python" -m volley_bringup.cli "$$@"\n' > $(VENV)/bin/volley
	@chmod +x $(VENV)/bin/volley
	$(ENV) && volley kernels
	@touch $@

check: build
	$(ENV) && ruff check . && ruff format --check . && \
	  mypy -p volley_description -p volley_common -p volley_control && python -m pytest -q -p no:cacheprovider checks

unit: build
	$(ENV) && python -m pytest -q -m "not slow" $(WS)/src/*/test

integration: build
	$(ENV) && python -m pytest -q tests

test: build
	$(ENV) && python -m pytest $(PYTEST_ARGS) $(WS)/src/*/test tests

demo: build
	$(ENV) && volley demo --scenario human && volley demo --scenario juggle

bench: build
	$(ENV) && python bench/sim_rtf.py && python bench/controller.py && python bench/deformation.py \
	  && python bench/bounds.py && python bench/torque_bound_figures.py && python bench/motion_database_figures.py \
	  && python bench/clock_cost.py && python bench/gc_pause.py && python bench/take_cost.py \
	  && python bench/cell_rtf.py

clean:
	rm -rf $(WS)/build $(WS)/install $(WS)/log $(STAMPS)
