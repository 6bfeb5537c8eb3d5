# `make demo` and `make test` do everything on a fresh machine: they create .venv when it is
# missing (or when setup.py changed) and install the package with its extras into it.
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed-stamp
EXTRAS ?= ros,sim,test,fleet

# Keep every DDS participant of tests and tools on this host.
export ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST
export RMW_IMPLEMENTATION ?= rmw_fastrtps_cpp

.PHONY: venv lint test demo bench clean

$(STAMP): setup.py
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[$(EXTRAS)]'
	@echo 'compiling the kernels (numba, once: about 30 s)'
	$(PY) -c 'from stability_monitor.analysis_files import load_kernels; load_kernels("all")'
	touch $(STAMP)

venv: $(STAMP)

lint: venv
	$(VENV)/bin/ruff check .
	$(VENV)/bin/mypy

test: lint
	$(PY) -m pytest -q

demo: venv
	$(VENV)/bin/stability-monitor demo --out demo_out

bench: venv
	$(PY) bench/bench_analyze.py

clean:
	rm -rf $(VENV) build *.egg-info demo_out
