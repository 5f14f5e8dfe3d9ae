# The two commands the README names: `make paper` (the main job) and `make test`.
# Both create the virtual environment and install everything on a fresh machine.
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed-stamp

.PHONY: install test paper bench clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --disable-pip-version-check -e '.[test]'
	touch $(STAMP)

install: $(STAMP)

test: $(STAMP)
	$(BIN)/python -m pytest -q

paper: $(STAMP)
	$(BIN)/sphconv run configs/paper.toml
	$(BIN)/sphconv plot results/paper --format png --format pdf
	$(BIN)/sphconv check results/paper

bench: $(STAMP)
	$(BIN)/python -m benchmarks.run

clean:
	rm -rf $(VENV) results/smoke results/paper-quick .pytest_cache
