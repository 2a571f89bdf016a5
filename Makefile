# edlmc developer and user targets. `make campaign` is the main job; `make test` runs the tests.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

.PHONY: install test test-fast lint campaign report compare figures docs-figures validate bench clean

RUN ?= runs/mad-highlands

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

install: $(STAMP)

test: $(STAMP)
	$(PY) -m pytest -q

# everything but the tests marked slow (process-level faults, the solve_ivp reference)
test-fast: $(STAMP)
	$(PY) -m pytest -q -m "not slow"

# ruff; mypy on the whole package at zero errors (pyproject's [tool.mypy]; its not-yet-clean
# list is empty, docs/architecture.md#layering); the import layers (same section).
lint: $(STAMP)
	$(VENV)/bin/ruff check edlmc tests benchmarks tools
	$(PY) tools/mypy_ratchet.py
	$(PY) tools/check_layers.py

# Main job: the mad-highlands Monte Carlo (200 cases per elevation, -2..+8 km MOLA, ~1 min on
# 2 cores), its feasibility summary and its report (RUN/report/index.html). Large chunks
# amortise the per-batch cost; the campaign file's own size is 1,000 cases per elevation.
CASES ?= 200
campaign: $(STAMP)
	$(VENV)/bin/edlmc campaign run mad-highlands --out $(RUN) --cases $(CASES) --chunk-size 275 --workers 2 --force
	$(VENV)/bin/edlmc campaign summary $(RUN)
	$(VENV)/bin/edlmc campaign report $(RUN)

report: $(STAMP)
	$(VENV)/bin/edlmc campaign report $(RUN)

# How high can each land: MAD, InSight and MER on the same dispersions, -3..+8 km MOLA
# (the built-in comparison landers-vs-mad at its 200 cases per elevation: ~6 min on 2 cores).
CMP_RUN ?= runs/landers-vs-mad
compare: $(STAMP)
	$(VENV)/bin/edlmc campaign run landers-vs-mad --out $(CMP_RUN) --workers 2 --force
	$(VENV)/bin/edlmc campaign report $(CMP_RUN)

# The mission paper's figures from nominal runs, into figures/.
figures: $(STAMP)
	$(PY) -m edlmc.reports.paper_figures figures

docs-figures: $(STAMP)
	$(PY) tools/make_docs_figures.py docs

validate: $(STAMP)
	$(VENV)/bin/edlmc validate

bench: $(STAMP)
	$(PY) benchmarks/run.py

clean:
	rm -rf $(VENV) build dist *.egg-info .pytest_cache .ruff_cache
