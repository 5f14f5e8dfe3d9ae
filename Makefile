# The two commands the README names: `make paper` (the main job) and `make test`.
# Both create the virtual environment and install everything on a fresh machine.
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed-stamp
DOCS_STAMP := $(VENV)/.docs-stamp
# pytest-xdist workers of `make test`: the suite is bound by Numba's first compiles, one
# core each, so two workers halve it on the 2-core CI machine (measured: 6.4 min against
# 11.6 min serial, same machine, empty Numba cache).
TEST_WORKERS ?= 2
# The core reference tests, also run as plain Python (NUMBA_DISABLE_JIT=1) so the
# pure-Python path of every jitted routine is checked too (RuntimeWarnings of the
# expected NaN paths are silenced: jitted code, with NumPy's error model, emits none).
NOJIT_TESTS ?= tests/test_reference.py tests/test_kernels.py tests/test_neighbours.py tests/test_policy.py \
               tests/test_cells.py tests/test_kernels_nd.py \
               tests/test_linalg.py tests/test_basis.py tests/test_methods.py

.PHONY: install test test-fast test-nojit wheel-check lint example paper paper-nd stress bench docs clean

# sphconv itself (editable, with the test extras) and the worked plugin example
# examples/cspm (its methods cspm and cspm_numpy, which the tests verify and run).
$(STAMP): pyproject.toml examples/cspm/pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --disable-pip-version-check -e '.[test]' -e ./examples/cspm
	touch $(STAMP)

install: $(STAMP)

# The full suite (what CI runs), then the core tests without the JIT.
test: $(STAMP)
	$(MAKE) --no-print-directory lint
	$(BIN)/python -m pytest -q -n $(TEST_WORKERS) --durations=25
	$(MAKE) --no-print-directory wheel-check
	$(MAKE) --no-print-directory test-nojit
	$(MAKE) --no-print-directory docs

# ruff, configured in pyproject.toml ([tool.ruff]), over the package, tests, benchmarks,
# tools and the example plugin.
lint: $(STAMP)
	$(BIN)/python -m ruff check sphconv tests benchmarks tools examples

# The edit loop: unit tests only (no whole studies, no worker processes).
test-fast: $(STAMP)
	$(BIN)/python -m pytest -q -m "not slow"

# The orders rk4-rk6 are left out here: without the JIT they run the very Python code
# of rk3 (one routine for every order p: methods/line/rkp.py, methods/cells/rk.py), only
# slower (25 of the 57 s); the JIT run above tests every order.
test-nojit: $(STAMP)
	NUMBA_DISABLE_JIT=1 $(BIN)/python -m pytest -q -p no:cacheprovider -W ignore::RuntimeWarning \
	    -k "not rk4 and not rk5 and not rk6" $(NOJIT_TESTS)

# A user's first run from `pip install` (issue 15, item 5): build the wheel from a copy
# of the sources (no stale build/ can leak into it), check that it holds the templates,
# py.typed and LICENSE, install it (not editable) into a fresh virtual environment (its
# dependencies from the package index; pip's cache makes that quick; --no-compile: only
# the modules a run imports get byte-compiled, on import), then in an empty
# folder outside the checkout: sphconv init, run, plot, check, python -m sphconv.
# Any failing step fails the target; the temporary folder is removed in every case.
WHEEL_FILES := $(wildcard sphconv/templates/*.toml) sphconv/py.typed
wheel-check: $(STAMP)
	@set -eu; start=$$(date +%s); tmp=$$(mktemp -d "$${TMPDIR:-/tmp}/sphconv-wheel-check.XXXXXX"); \
	trap 'rm -rf "$$tmp"' EXIT; trap 'exit 130' INT TERM; \
	mkdir "$$tmp/src" "$$tmp/dist" "$$tmp/work"; \
	tar -cf - --exclude=__pycache__ --exclude='*.nbi' --exclude='*.nbc' \
	    pyproject.toml README.md LICENSE sphconv | tar -xf - -C "$$tmp/src"; \
	echo "wheel-check: building the wheel"; \
	$(BIN)/python -m pip wheel --quiet --no-deps -w "$$tmp/dist" "$$tmp/src"; \
	whl=$$(ls "$$tmp"/dist/sphconv-*.whl); \
	$(BIN)/python -c 'import sys, zipfile; names = zipfile.ZipFile(sys.argv[1]).namelist(); \
	missing = [n for n in sys.argv[2:] if n not in names]; \
	missing += [] if any(n.endswith(".dist-info/licenses/LICENSE") for n in names) else ["LICENSE"]; \
	sys.exit("wheel-check: the wheel lacks " + ", ".join(missing) if missing else 0)' \
	    "$$whl" $(WHEEL_FILES); \
	echo "wheel-check: installing $$(basename "$$whl") into a fresh virtual environment"; \
	$(PYTHON) -m venv "$$tmp/venv"; \
	"$$tmp/venv/bin/python" -m pip install --quiet --disable-pip-version-check --no-compile \
	    "$$whl"; \
	cd "$$tmp/work"; \
	export PATH="$$tmp/venv/bin:$$PATH"; unset PYTHONPATH NUMBA_CACHE_DIR; \
	echo "wheel-check: in $$PWD"; \
	python -c 'import sphconv, sys; f = sphconv.__file__; \
	sys.exit(0 if f.startswith(sys.argv[1]) else "wheel-check: imported " + f)' "$$tmp/venv/"; \
	python -m sphconv --version; \
	sphconv init --template smoke; \
	sphconv run smoke.toml; \
	sphconv plot results/smoke; \
	sphconv check results/smoke; \
	echo "wheel-check: installing the plugin example from its wheel"; \
	cd "$(CURDIR)"; mkdir "$$tmp/cspm"; tar -cf - --exclude=__pycache__ --exclude='*.egg-info' \
	    --exclude='*.nbi' --exclude='*.nbc' -C examples/cspm pyproject.toml sphconv_cspm | tar -xf - -C "$$tmp/cspm"; \
	"$$tmp/venv/bin/python" -m pip wheel --quiet --no-deps -w "$$tmp/dist" "$$tmp/cspm"; \
	"$$tmp/venv/bin/python" -m pip install --quiet --disable-pip-version-check --no-compile \
	    --no-deps "$$tmp"/dist/sphconv_cspm-*.whl; \
	cd "$$tmp/work"; sphconv list | grep -q "^  cspm .*plugin" || { echo "wheel-check: cspm not listed"; exit 1; }; \
	echo "wheel-check: ok ($$(( $$(date +%s) - start )) s)"

# The worked plugin example (examples/cspm): CSPM beside the paper's methods in 1D and
# 2D, into results/cspm (about a minute).
example: $(STAMP)
	$(BIN)/sphconv verify-method cspm
	$(BIN)/sphconv run examples/cspm/study.toml --out results/cspm
	$(BIN)/sphconv plot results/cspm --format png
	$(BIN)/sphconv check results/cspm --report results/cspm/report.md
	$(BIN)/python -m tools.readme

paper: $(STAMP)
	$(BIN)/sphconv run configs/paper.toml
	$(BIN)/sphconv plot results/paper --format png --format pdf
	$(BIN)/sphconv check results/paper --report results/paper/report.md
	$(BIN)/python -m tools.readme

# The paper's tests in 2D and 3D (configs/paper2d.toml, paper3d.toml): the second
# README command, about half an hour on two cores (the 1D `make paper` takes a minute).
paper-nd: $(STAMP)
	$(BIN)/sphconv run configs/paper2d.toml
	$(BIN)/sphconv run configs/paper3d.toml
	$(BIN)/sphconv plot results/paper2d --format png --format pdf
	$(BIN)/sphconv plot results/paper3d --format png --format pdf
	$(BIN)/sphconv check results/paper2d --report results/paper2d/report.md
	$(BIN)/sphconv check results/paper3d --report results/paper3d/report.md
	$(BIN)/python -m tools.readme

stress: $(STAMP)
	$(BIN)/sphconv run configs/stress.toml
	$(BIN)/sphconv matrix results/stress
	$(BIN)/sphconv run configs/stress_nd.toml
	$(BIN)/sphconv matrix results/stress_nd
	$(BIN)/python -m tools.readme

bench: $(STAMP)
	$(BIN)/python -m benchmarks.run
	$(BIN)/python -m tools.readme

# The documentation as a website (docs/conf.py: the Markdown pages of docs/ and the API
# reference), into docs/_build/html; any warning fails it (-W; -n: every reference must
# resolve, a broken internal link included). The docs extra is installed once.
$(DOCS_STAMP): $(STAMP) pyproject.toml
	$(BIN)/python -m pip install --quiet --disable-pip-version-check -e '.[docs]'
	touch $(DOCS_STAMP)

docs: $(DOCS_STAMP)
	$(BIN)/python -m sphinx -b html -W --keep-going -n -q docs docs/_build/html
	@echo "docs: docs/_build/html/index.html"

# Removes the environment, the scratch results and Numba's compiled cache (the *.nbi
# index and *.nbc code files beside the sources, and NUMBA_CACHE_DIR if it is set).
clean:
	rm -rf $(VENV) results/smoke results/paper-quick results/bench/quick .pytest_cache .hypothesis docs/_build
	find sphconv benchmarks tests -name '*.nbi' -delete -o -name '*.nbc' -delete
	find sphconv benchmarks tests -name __pycache__ -type d -empty -delete
	$(if $(NUMBA_CACHE_DIR),find "$(NUMBA_CACHE_DIR)" -name "*.nbi" -delete -o -name "*.nbc" -delete)
