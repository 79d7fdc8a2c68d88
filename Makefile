# Two commands on a fresh machine: `make demo` and `make test` (see README.md).
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
# Every install takes the exact versions (and hashes) of the lock files in requirements/
# (made by `make lock`, see CONTRIBUTING.md): `make demo` the runtime lock, `make test` the
# dev lock (the runtime lock plus pytest, ruff, mypy, ...). mmctrl itself is installed
# editable with no dependencies of its own resolution. Two stamps, each redone when
# pyproject.toml or its lock changes.
RUNTIME_LOCK := requirements/runtime.lock
DEV_LOCK := requirements/dev.lock
RUNTIME_STAMP := $(VENV)/.mmctrl-runtime
DEV_STAMP := $(VENV)/.mmctrl-dev
PIP_LOCKED := -m pip install --quiet --require-hashes --no-deps
PIP_SELF := -m pip install --quiet --no-deps --no-build-isolation -e .
LATEST_VENV ?= .venv-latest
UV_COMPILE := compile --quiet --python-version 3.11 --python-platform x86_64-manylinux_2_28 \
	--generate-hashes --no-header

.PHONY: setup setup-dev warmup demo test test-latest lock lint typecheck unit browser benchmark clean

$(PY):
	$(PYTHON) -m venv $(VENV)

$(RUNTIME_STAMP): pyproject.toml $(RUNTIME_LOCK) | $(PY)
	$(PY) $(PIP_LOCKED) -r $(RUNTIME_LOCK)
	$(PY) $(PIP_SELF)
	@touch $@

# numba compiles every kernel the commands reach, once (quick when they are cached), so no
# later command compiles (`mmctrl warmup`; redone by every `make setup` and `make demo`)
warmup: $(RUNTIME_STAMP)
	$(VENV)/bin/mmctrl warmup

$(DEV_STAMP): pyproject.toml $(DEV_LOCK) | $(PY)
	$(PY) $(PIP_LOCKED) -r $(DEV_LOCK)
	$(PY) $(PIP_SELF)
	@touch $(RUNTIME_STAMP) $@

setup: warmup

setup-dev: $(DEV_STAMP)

# The main job: the paper's Case A comparison and Case B, with figures, reports (with the
# scenarios' studies, which the reports' notes cite) and replays.
demo: warmup
	$(VENV)/bin/mmctrl compare case-a --studies --out results/case-a --replay results/case-a/replay.html
	$(VENV)/bin/mmctrl compare case-b --studies --out results/case-b --replay results/case-b/replay.html
	@echo "Reports: results/case-a/report.html and results/case-b/report.html"
	@echo "Replays: results/case-a/replay.html and results/case-b/replay.html"
	@echo "Run mmctrl yourself: $(VENV)/bin/mmctrl --help (or: source $(VENV)/bin/activate)"

# Debian's packages some tests use: headless Chromium (the meshcat replay's browser tests)
# and strace (the trust tests that no file outside the robot's folders is opened). Each is
# installed when missing and we are root with apt; otherwise its tests are skipped.
browser:
	@missing=""; command -v chromium >/dev/null 2>&1 || missing="chromium"; \
	command -v strace >/dev/null 2>&1 || missing="$$missing strace"; \
	if [ -n "$$missing" ]; then \
	  if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then \
	    echo "installing Debian's$$missing for the tests"; \
	    (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $$missing >/dev/null) \
	      || echo "warning: could not install$$missing; their tests will be skipped"; \
	  else echo "warning:$$missing not found; their tests will be skipped"; fi; fi

lint: setup-dev
	$(PY) -m ruff check mmctrl tests demos benchmarks requirements
	$(PY) -m ruff format --check mmctrl tests demos benchmarks requirements

typecheck: setup-dev
	$(PY) -m mypy mmctrl

# The suite on every core (pytest-xdist; a test file stays on one worker, so its
# module-scoped runs are made once); TEST_WORKERS=0 runs it in this one process.
TEST_WORKERS ?= auto
unit: setup-dev
	$(PY) -m pytest -q -n $(TEST_WORKERS) --dist loadfile

test: setup-dev browser lint typecheck unit

# Drift check for users who install mmctrl without the lock (not part of CI): a throwaway
# environment from pyproject.toml's ranges at their newest versions; prints the versions
# that differ from the lock, then runs the suite with bit-exact pins read as tolerances.
test-latest:
	rm -rf $(LATEST_VENV)
	$(PYTHON) -m venv $(LATEST_VENV)
	$(LATEST_VENV)/bin/python -m pip install --quiet --upgrade --upgrade-strategy eager -e '.[dev]' -r requirements/build.in
	$(LATEST_VENV)/bin/python requirements/drift.py $(DEV_LOCK)
	MMCTRL_DRIFT=1 $(LATEST_VENV)/bin/python -m pytest -q

# Refresh the lock files (needs `uv`: pip install uv); then run `make test` and re-measure
# README's figures (CONTRIBUTING.md, "The lock file").
lock:
	uv pip $(UV_COMPILE) pyproject.toml requirements/build.in -o $(RUNTIME_LOCK)
	uv pip $(UV_COMPILE) pyproject.toml requirements/build.in --extra dev -c $(RUNTIME_LOCK) -o $(DEV_LOCK)

benchmark: setup-dev
	$(PY) benchmarks/closed_loop.py

clean:
	rm -rf results .pytest_cache .mypy_cache .ruff_cache $(LATEST_VENV)
