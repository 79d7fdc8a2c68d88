# Two commands on a fresh machine: `make demo` and `make test` (see README.md).
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.mmctrl-installed

.PHONY: setup demo test lint typecheck unit browser benchmark clean

$(STAMP): pyproject.toml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[dev]'
	@touch $(STAMP)

setup: $(STAMP)

# The main job: the paper's Case A comparison (and Case B) with figures and a report.
demo: setup
	$(VENV)/bin/mmctrl compare case-a --out results/case-a --replay results/case-a/replay.html
	$(VENV)/bin/mmctrl compare case-b --out results/case-b
	@echo "Reports: results/case-a/report.html and results/case-b/report.html"

# Headless Chromium for the browser tests of the meshcat replay (Debian's package).
browser:
	@command -v chromium >/dev/null 2>&1 || { \
	  if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then \
	    echo "installing Debian's chromium for the browser tests"; \
	    (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null) \
	      || echo "warning: could not install chromium; browser tests will be skipped"; \
	  else echo "warning: chromium not found; browser tests will be skipped"; fi; }

lint: setup
	$(PY) -m ruff check mmctrl tests demos benchmarks
	$(PY) -m ruff format --check mmctrl tests demos benchmarks

typecheck: setup
	$(PY) -m mypy mmctrl

unit: setup
	$(PY) -m pytest -q

test: setup browser lint typecheck unit

benchmark: setup
	$(PY) benchmarks/closed_loop.py

clean:
	rm -rf results .pytest_cache .mypy_cache .ruff_cache
