# wovenscan -- the two commands of README: `make demo` and `make test`.
# Each creates/reuses .venv, installs the system libraries open3d and off-screen
# pyvista need, and CHOLMOD (SuiteSparse) with an optimised BLAS and a C compiler for
# scikit-sparse, which pip builds from source (as root; otherwise it prints the apt
# command and stops), then the package with its test extras.

PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
SYSDEPS := libusb-1.0-0 libegl1 libgl1-mesa-dri libosmesa6 libgomp1 \
           libsuitesparse-dev libopenblas0-pthread gcc libc6-dev python3-dev
DEMO_SCENE ?= data/samples/bi3_woven
PYTEST_ARGS ?=

.PHONY: demo test test-all sysdeps venv bench bench-setup clean

demo: $(STAMP)
	$(PY) -m wovenscan process $(DEMO_SCENE)

test: $(STAMP)
	$(PY) -m pytest -q -m "not slow" -n 2 $(PYTEST_ARGS)

test-all: $(STAMP)
	$(PY) -m pytest -q -n 2 $(PYTEST_ARGS)

sysdeps:
	@missing=""; for p in $(SYSDEPS); do \
	  dpkg-query -W -f='$${Status}' $$p 2>/dev/null | grep -q "install ok installed" || missing="$$missing $$p"; \
	done; \
	if [ -n "$$missing" ]; then \
	  if [ "$$(id -u)" = "0" ]; then \
	    echo "installing system libraries:$$missing"; \
	    DEBIAN_FRONTEND=noninteractive apt-get update -qq && \
	    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends $$missing; \
	  else \
	    echo "missing system libraries:$$missing"; \
	    echo "run: sudo apt-get update && sudo apt-get install -y$$missing"; exit 1; \
	  fi; \
	fi

$(STAMP): pyproject.toml | sysdeps
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e ".[test,cluster]"
	touch $(STAMP)

venv: $(STAMP)

# Peers for the benchmarks under pipelines/ (never needed by the tests): Python
# packages into the venv, and (as root) Octave for MERLIN2 and the CloudCompare CLI.
BENCH_PIP := libigl point-cloud-utils pymeshlab small-gicp triangle rtree cholespy scikit-fem pypardiso
BENCH_APT := octave cloudcompare
MERLIN ?=

bench-setup: $(STAMP)
	$(PY) -m pip install -q $(BENCH_PIP)
	@if [ "$$(id -u)" = "0" ]; then \
	  DEBIAN_FRONTEND=noninteractive apt-get update -qq && \
	  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends $(BENCH_APT); \
	else echo "for MERLIN2 and CloudCompare: sudo apt-get install -y $(BENCH_APT)"; fi

# every benchmark, one after the other (run on a quiet machine; ~30 min).
# MERLIN=path/to/MERLIN2_v1.1/MERLIN2_v1.1 adds the MERLIN2 comparison.
bench: bench-setup
	$(PY) pipelines/bench_distance.py
	$(PY) pipelines/bench_registration.py
	$(PY) pipelines/bench_curvature.py
	$(PY) pipelines/bench_solver.py --max-nodes 1.2e5 $(if $(MERLIN),--merlin $(MERLIN))
	$(PY) pipelines/bench_solver.py --peers --max-nodes 1.2e5 --rounds 3
	$(PY) pipelines/bench_batch.py
	$(PY) pipelines/bench_meshing.py
	$(PY) pipelines/bench_io.py
	$(PY) pipelines/bench_shells.py

clean:
	rm -rf $(VENV) .pytest_cache
