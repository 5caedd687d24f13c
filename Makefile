# Two entry points on a fresh machine: `make demo` (the embedded PRISM demo) and `make test`.
# Both create the virtual environment from the committed lock files on first use.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
OUT ?= prism-report
# where `make lock` looks for torch's CPU build (requirements-torch.lock then names it for installs)
TORCH_INDEX ?= https://download.pytorch.org/whl/cpu
PIP_LOCKED := $(BIN)/pip install --no-input --require-hashes --no-deps

.PHONY: demo test test-fast test-compose lock lock-add bench install

LOCKS := requirements-torch.lock requirements.lock requirements-dev.lock

$(BIN)/.installed: $(LOCKS) pyproject.toml
	@$(PYTHON) -c 'import sys; v = sys.version_info; sys.exit(0 if v[:2] == (3, 11) and v[:3] >= (3, 11, 3) else 1)' || { \
	  echo "the lock files are for CPython 3.11.3 or a later 3.11 (below 3.11.3 redis needs async-timeout, which they lack); run with PYTHON=python3.11 (or pip install -e '.[dev]')" >&2; \
	  exit 1; }
	$(PYTHON) -m venv $(VENV)
	$(PIP_LOCKED) -r requirements-torch.lock
	$(PIP_LOCKED) -r requirements.lock
	$(PIP_LOCKED) -r requirements-dev.lock
	$(BIN)/pip install --no-input --no-deps --no-build-isolation -e .
	touch $@

install: $(BIN)/.installed

demo: $(BIN)/.installed
	$(BIN)/prism demo --out $(OUT)

# the whole suite: lint, format check, type-check (mypy strict on prism_core, [tool.mypy]), then every test
# (services started, Chromium installed if needed)
test: $(BIN)/.installed
	scripts/ensure-services
	scripts/ensure-chromium
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/python -m mypy
	$(BIN)/python -m pytest

# the unit lane: lint, type-check, then everything but the tests marked slow (whole campaigns,
# real processes, the browser)
test-fast: $(BIN)/.installed
	scripts/ensure-services
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/python -m mypy
	$(BIN)/python -m pytest -m "not slow"

# the docker compose stack run for real: built offline if need be (scripts/compose-images), three
# workers, campaigns over HTTP, containers killed and restarted; installs and starts docker if missing
test-compose: $(BIN)/.installed
	scripts/ensure-docker
	$(BIN)/python -m pytest -m compose -s tests/services/test_compose_stack.py

# re-resolve every dependency to its newest allowed version with hashes; review and commit the diff
lock:
	PYTHON=$(PYTHON) TORCH_INDEX=$(TORCH_INDEX) scripts/lock

# add what pyproject.toml gained to the locks, keeping every existing pin (no upgrade)
lock-add:
	KEEP_PINS=1 PYTHON=$(PYTHON) TORCH_INDEX=$(TORCH_INDEX) scripts/lock

bench: $(BIN)/.installed
	$(BIN)/prism bench rollouts
