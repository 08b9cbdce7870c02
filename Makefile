# The whole set-up is two commands: `make demo` and `make test`. Each creates .venv when missing and
# installs the exact versions in the committed locks (requirements*.lock, with hashes);
# `make lock` refreshes the locks from pyproject.toml.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
TEST_STAMP := $(VENV)/.installed-test
PIP := $(BIN)/python -m pip --quiet
UV_VERSION := 0.13.15
# pip writes the bytecode of what it installs, but not of an editable install: our own modules
# are compiled here, or every start compiles them again where PYTHONDONTWRITEBYTECODE is set.
COMPILE_OURS := $(BIN)/python -m compileall -q plans runtime drivers calibration
COMPILE := $(BIN)/uv pip compile pyproject.toml --generate-hashes --python-version 3.11 --quiet

.PHONY: demo test test-fast lint bench lock clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(PIP) install pip==26.3.1

$(STAMP): requirements.lock pyproject.toml | $(BIN)/python
	$(PIP) install --require-hashes --no-deps -r requirements.lock
	$(PIP) install --no-deps -e .
	$(COMPILE_OURS)
	touch $@

$(TEST_STAMP): requirements-test.lock pyproject.toml | $(BIN)/python
	$(PIP) install --require-hashes --no-deps -r requirements-test.lock
	$(PIP) install --no-deps -e .
	$(COMPILE_OURS)
	touch $@ $(STAMP)

demo: $(STAMP)
	$(BIN)/micad demo

# The full suite on every core (pytest-xdist): each test module whole on one worker, the
# real-time modules one after another on one worker (tests/conftest.py REAL_TIME).
test: $(TEST_STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/python -m pytest -q -n auto --dist loadgroup

# The unit tests alone (no simulator, CLI, subprocess or real-time wait): tests/conftest.py
test-fast: $(TEST_STAMP)
	MICAD_TEST_TIER=fast $(BIN)/python -m pytest -q -m "not full"

lint: $(TEST_STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

bench: $(STAMP)
	for b in benchmarks/*.py; do echo "== $$b"; $(BIN)/python $$b || exit 1; done

# Refresh both locks (newest versions pyproject.toml allows); commit them after `make test` passes.
lock: | $(BIN)/python
	$(PIP) install uv==$(UV_VERSION)
	$(COMPILE) --upgrade -o requirements.lock
	$(COMPILE) --extra test -c requirements.lock -o requirements-test.lock

clean:
	rm -rf $(VENV) runs build *.egg-info
