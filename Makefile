# The two commands the README names: `make paper` (the main job) and `make test`.
# Both create the virtual environment and install everything on a fresh machine.
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed-stamp

.PHONY: install test paper stress bench clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --disable-pip-version-check -e '.[test]'
	touch $(STAMP)

install: $(STAMP)

test: $(STAMP)
	$(BIN)/python -m pytest -q

paper: $(STAMP)
	$(BIN)/sphconv run configs/paper.toml --threads 1
	$(BIN)/sphconv plot results/paper --format png --format pdf
	$(BIN)/sphconv check results/paper --report results/paper/report.md
	$(BIN)/python -m sphconv.readme

stress: $(STAMP)
	$(BIN)/sphconv run configs/stress.toml
	$(BIN)/sphconv matrix results/stress
	$(BIN)/python -m sphconv.readme

bench: $(STAMP)
	$(BIN)/python -m benchmarks.run
	$(BIN)/python -m sphconv.readme

clean:
	rm -rf $(VENV) results/smoke results/paper-quick .pytest_cache
