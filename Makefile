# The two commands the README names: `make paper` (the main job) and `make test`.
# Both create the virtual environment and install everything on a fresh machine.
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed-stamp
# The core reference tests, also run as plain Python (NUMBA_DISABLE_JIT=1) so the
# pure-Python path of every jitted routine is checked too (RuntimeWarnings of the
# expected NaN paths are silenced: jitted code, with NumPy's error model, emits none).
NOJIT_TESTS ?= tests/test_reference.py tests/test_kernels.py tests/test_neighbours.py \
               tests/test_cells.py tests/test_kernels_nd.py \
               tests/test_linalg.py tests/test_basis.py tests/test_methods.py

.PHONY: install test test-fast test-nojit paper paper-nd stress bench clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --disable-pip-version-check -e '.[test]'
	touch $(STAMP)

install: $(STAMP)

# The full suite (what CI runs), then the core tests without the JIT.
test: $(STAMP)
	$(BIN)/python -m pytest -q
	$(MAKE) --no-print-directory test-nojit

# The edit loop: unit tests only (no whole studies, no worker processes).
test-fast: $(STAMP)
	$(BIN)/python -m pytest -q -m "not slow"

test-nojit: $(STAMP)
	NUMBA_DISABLE_JIT=1 $(BIN)/python -m pytest -q -p no:cacheprovider -W ignore::RuntimeWarning $(NOJIT_TESTS)

paper: $(STAMP)
	$(BIN)/sphconv run configs/paper.toml
	$(BIN)/sphconv plot results/paper --format png --format pdf
	$(BIN)/sphconv check results/paper --report results/paper/report.md
	$(BIN)/python -m sphconv.readme

# The paper's tests in 2D and 3D (configs/paper2d.toml, paper3d.toml): the second
# README command, about half an hour on two cores (the 1D `make paper` takes a minute).
paper-nd: $(STAMP)
	$(BIN)/sphconv run configs/paper2d.toml
	$(BIN)/sphconv run configs/paper3d.toml
	$(BIN)/sphconv plot results/paper2d --format png --format pdf
	$(BIN)/sphconv plot results/paper3d --format png --format pdf
	$(BIN)/sphconv check results/paper2d --report results/paper2d/report.md
	$(BIN)/sphconv check results/paper3d --report results/paper3d/report.md
	$(BIN)/python -m sphconv.readme

stress: $(STAMP)
	$(BIN)/sphconv run configs/stress.toml
	$(BIN)/sphconv matrix results/stress
	$(BIN)/sphconv run configs/stress_nd.toml
	$(BIN)/sphconv matrix results/stress_nd
	$(BIN)/python -m sphconv.readme

bench: $(STAMP)
	$(BIN)/python -m benchmarks.run
	$(BIN)/python -m sphconv.readme

# Removes the environment, the scratch results and Numba's compiled cache (the *.nbi
# index and *.nbc code files beside the sources, and NUMBA_CACHE_DIR if it is set).
clean:
	rm -rf $(VENV) results/smoke results/paper-quick results/bench/quick .pytest_cache .hypothesis
	find sphconv benchmarks tests -name '*.nbi' -delete -o -name '*.nbc' -delete
	find sphconv benchmarks tests -name __pycache__ -type d -empty -delete
	$(if $(NUMBA_CACHE_DIR),find "$(NUMBA_CACHE_DIR)" -name "*.nbi" -delete -o -name "*.nbc" -delete)
