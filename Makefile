# Bootstraps a virtual environment from $(PYTHON), installs the package with its
# test extra, then runs.  `make test PYTHON=python3.12 VENV=.venv312` selects
# another interpreter (drake 1.58 on Python >= 3.12; 1.51.1 on 3.11).
PYTHON ?= python3
VENV ?= .venv
PYTEST_ARGS ?=
JOBS ?= 2
STAMP := $(VENV)/.installed

.PHONY: venv test test-fast demo clean

$(STAMP): pyproject.toml setup.py
	rm -rf $(VENV)
	$(PYTHON) -m venv $(VENV)
	$(VENV)/bin/python -m pip install --quiet --upgrade pip
	$(VENV)/bin/python -m pip install --quiet -e '.[test]'
	$(VENV)/bin/python -c "import pydrake, sys; from importlib.metadata import version; print('python', sys.version.split()[0], 'drake', version('drake'))"
	touch $(STAMP)

venv: $(STAMP)

# One BLAS thread per test worker: the workers already fill the cores, and BLAS threads
# on top of them make small matrix products much slower under contention.
THREADS := OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1 MKL_NUM_THREADS=1

test: $(STAMP)
	$(THREADS) $(VENV)/bin/python -m pytest -q -n $(JOBS) $(PYTEST_ARGS)

test-fast: $(STAMP)
	$(THREADS) $(VENV)/bin/python -m pytest -q -n $(JOBS) -m "not slow" $(PYTEST_ARGS)

demo: $(STAMP)
	$(VENV)/bin/cubli-drake demo

clean:
	rm -rf .venv .venv312 build *.egg-info .pytest_cache
