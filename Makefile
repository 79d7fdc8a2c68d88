# Two commands on a fresh machine: `make demo` and `make test` (see README.md).
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
# Two stamps: `make demo` needs the runtime dependencies only (`pip install -e .`);
# `make test` adds the dev extra (pytest, ruff, mypy, ...). Each is redone when
# pyproject.toml changes.
RUNTIME_STAMP := $(VENV)/.mmctrl-runtime
DEV_STAMP := $(VENV)/.mmctrl-dev

.PHONY: setup setup-dev demo test lint typecheck unit browser benchmark clean

$(PY):
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip

$(RUNTIME_STAMP): pyproject.toml | $(PY)
	$(PY) -m pip install --quiet -e .
	@touch $@

$(DEV_STAMP): pyproject.toml | $(PY)
	$(PY) -m pip install --quiet -e '.[dev]'
	@touch $(RUNTIME_STAMP) $@

setup: $(RUNTIME_STAMP)

setup-dev: $(DEV_STAMP)

# The main job: the paper's Case A comparison and Case B, with figures, reports and replays.
demo: setup
	$(VENV)/bin/mmctrl compare case-a --out results/case-a --replay results/case-a/replay.html
	$(VENV)/bin/mmctrl compare case-b --out results/case-b --replay results/case-b/replay.html
	@echo "Reports: results/case-a/report.html and results/case-b/report.html"
	@echo "Replays: results/case-a/replay.html and results/case-b/replay.html"
	@echo "Run mmctrl yourself: $(VENV)/bin/mmctrl --help (or: source $(VENV)/bin/activate)"

# Headless Chromium for the browser tests of the meshcat replay (Debian's package).
browser:
	@command -v chromium >/dev/null 2>&1 || { \
	  if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then \
	    echo "installing Debian's chromium for the browser tests"; \
	    (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null) \
	      || echo "warning: could not install chromium; browser tests will be skipped"; \
	  else echo "warning: chromium not found; browser tests will be skipped"; fi; }

lint: setup-dev
	$(PY) -m ruff check mmctrl tests demos benchmarks
	$(PY) -m ruff format --check mmctrl tests demos benchmarks

typecheck: setup-dev
	$(PY) -m mypy mmctrl

unit: setup-dev
	$(PY) -m pytest -q

test: setup-dev browser lint typecheck unit

benchmark: setup-dev
	$(PY) benchmarks/closed_loop.py

clean:
	rm -rf results .pytest_cache .mypy_cache .ruff_cache
