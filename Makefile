# dcmap: manipulator dynamic capability maps.
#   make map ROBOT=puma560   bootstrap .venv if missing, map the robot's default grid (and its report)
#   make test                bootstrap .venv if missing, run the whole test suite
#   make test-fast           the suite without its slow tier (the inner loop, under 3 minutes)
#   make test-corpus         every example-robot-data arm through init + map + verify (~5 minutes)
#   make test-random         the whole suite in a shuffled order (SEED=N repeats an order)
#   make test-browser        the report and the docs site in headless Chromium (apt-get install -y chromium)
#   make lint                bootstrap .venv if missing, run ruff and mypy
#   make bench               bootstrap .venv (with the bench extra), print throughput figures
#   make docs                bootstrap .venv, build the docs site offline in strict mode -> docs/_build/html
ROBOT ?= puma560
# Extra options of `pipeline map`, e.g. MAP_ARGS=--overwrite after a code or config change.
MAP_ARGS ?=
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

# The suite runs on WORKERS pytest-xdist workers (a whole test file per worker, so that a file's
# module-scoped runs are built once); WORKERS=0 runs it in this process. A single file runs
# simply: `.venv/bin/python -m pytest tests/model/test_grid.py`.
WORKERS ?= 2
XDIST := $(if $(filter 0,$(WORKERS)),,-n $(WORKERS) --dist loadfile)

# Shuffled order: modules and the tests within each module (pytest-random-order; it does not
# reseed the global RNGs, and no test relies on them).
SEED ?= $(shell date +%s)

.PHONY: setup map test test-fast test-corpus test-random test-browser lint bench clean urdf docs

setup: $(STAMP)

# Re-created only when pyproject.toml changes (idempotent otherwise).
$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e ".[dev,bench,docs]"
	touch $(STAMP)

map: $(STAMP)
	$(PY) -m pipeline map $(ROBOT) $(MAP_ARGS)
	$(PY) -m pipeline stats $(ROBOT)
	$(PY) -m pipeline record $(ROBOT)
	$(PY) -m pipeline plot $(ROBOT)
	$(PY) -m pipeline report $(ROBOT)

# The browser tier (marker `browser`) runs only in `make test-browser`, the corpus (marker `corpus`)
# only in `make test-corpus`.
test: $(STAMP)
	$(PY) -m pytest $(XDIST) -m "not browser and not corpus"

test-fast: $(STAMP)
	$(PY) -m pytest $(XDIST) -m "not slow and not browser and not corpus"

test-random: $(STAMP)
	$(PY) -m pytest $(XDIST) -m "not browser and not corpus" --random-order-bucket=module --random-order-seed=$(SEED)

# report.html and the docs site in Debian's headless Chromium: no console error, no network
# request, every figure loaded. Chromium missing is a failure, not a skip.
test-browser: $(STAMP)
	$(PY) -m pytest -m browser

# every example-robot-data manipulator chain through init + map + verify (marker `corpus`).
test-corpus: $(STAMP)
	$(PY) -m pytest -m corpus -s tests/e2e/test_corpus.py

# ruff (pyflakes, pycodestyle, isort, bugbear, pyupgrade), ruff format (no drift) and mypy, as configured in pyproject.toml.
lint: $(STAMP)
	$(PY) -m ruff check pipeline tests examples
	$(PY) -m ruff format --check pipeline tests examples
	$(PY) -m mypy

# Strict: any warning (a broken link, a missing page, a failing notebook cell) fails the build.
docs: $(STAMP)
	$(PY) -m sphinx -W --keep-going -q -b html docs docs/_build/html
	@echo "docs: docs/_build/html/index.html"

bench: $(STAMP)
	$(PY) -m pipeline.bench

# Regenerate the URDFs built from published parameters (PUMA 560 AKB, planar arms).
urdf: $(STAMP)
	$(PY) -m pipeline.model.puma560 configs/urdf/puma560.urdf
	$(PY) -m pipeline.model.planar configs/urdf

clean:
	rm -rf $(VENV)
