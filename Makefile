# Two entry points: `make demo` (main job) and `make test` (whole suite); `make unit-fast` is
# the quick tier of the suite.
# Both create .venv if missing and install everything from requirements.txt.
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: demo test lint typecheck unit unit-fast bench clean

$(STAMP): requirements.txt setup.py setup.cfg
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -r requirements.txt
	# JRC's wltp package: only as the independent reference for the shipped cycle tables.
	$(PY) -m pip install -q --no-deps wltp==0.1.2a0
	$(PY) -m pip install -q --no-deps -e .
	touch $(STAMP)

# compile the numba kernels into their on-disk cache (not on the first demo run, not in every
# node at start-up): again whenever a file that defines a kernel changes, as after a checkout
KERNEL_SRC := $(wildcard hev_ecms_ros/core/ems/_jit/*.py) hev_ecms_ros/core/_markov_jit.py \
	hev_ecms_ros/core/ems/kernel_layout.py
KERNELS := $(VENV)/.kernels
$(KERNELS): $(STAMP) $(KERNEL_SRC)
	HEV_ECMS_KERNELS=numba $(PY) -c "from hev_ecms_ros.core.ems.warmup import warm; warm()"
	touch $(KERNELS)

demo: $(KERNELS)
	$(VENV)/bin/hev-ecms demo

lint: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

typecheck: $(STAMP)
	$(VENV)/bin/mypy

# the whole suite on both cores (pytest-xdist): first every test not marked ros, then the ROS
# tier; --dist loadfile keeps a module on one worker, so its module-scoped set-up (a leased
# domain, an imported bag, an offline run) is made once, as in a serial run
unit: $(KERNELS)
	$(PY) -m pytest -q --durations=20 -m "not ros" -n 2 --dist loadfile
	$(PY) -m pytest -q --durations=20 -m ros -n 2 --dist loadfile

test: lint typecheck unit

# the fast tier: no ROS processes, no slow tests (test/conftest.py marks every test that uses
# the ROS isolation fixtures as ros)
unit-fast: $(KERNELS)
	$(PY) -m pytest -q -m "not ros and not slow" -p no:cacheprovider -n 2

# FASTSim (benchmark-only anchor) lives in its own venv so it cannot move the pinned stack.
FASTSIM_VENV := .venv-fastsim
$(FASTSIM_VENV)/.installed: benchmarks/requirements-fastsim.txt
	test -x $(FASTSIM_VENV)/bin/python || $(PYTHON) -m venv $(FASTSIM_VENV)
	$(FASTSIM_VENV)/bin/python -m pip install -q -r benchmarks/requirements-fastsim.txt
	touch $@

bench: $(KERNELS) $(FASTSIM_VENV)/.installed
	FASTSIM_PYTHON=$(FASTSIM_VENV)/bin/python $(PY) -m benchmarks

clean:
	rm -rf $(VENV) $(FASTSIM_VENV) build install log .pytest_cache .mypy_cache
