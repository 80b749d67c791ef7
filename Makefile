# Two commands for a fresh clone:
#   make run    creates .venv, installs, serves the API, the page and the viewer (PUMA 600 example)
#   make test   creates .venv, installs, installs Debian's chromium and redis-server if missing, runs the whole suite
# Settings of the service come from OCQS_* environment variables (see README.md, "Limits").
PYTHON      ?= python3
VENV        := .venv
BIN         := $(VENV)/bin
EXTRAS      := test,bench,refine,ray
# Rebuilt whenever pyproject.toml, requirements.lock (or this file) is newer than it: the install re-runs then.
STAMP       := $(VENV)/.installed
CHROMIUM    := /usr/bin/chromium
REDIS       := /usr/bin/redis-server
PYTEST_ARGS ?=
PIP_TOOLS   := pip-tools==7.6.2
LOCK_ARGS   ?=

.PHONY: run test lint venv kernels chromium redis lock lock-check clean

# The exact versions of requirements.lock (every dependency and the extras in EXTRAS), then
# the package itself without resolving anything again.
$(STAMP): pyproject.toml requirements.lock Makefile
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet -r requirements.lock
	$(BIN)/python -m pip install --quiet --no-deps --editable .
	@touch $(STAMP)

venv: $(STAMP)

# The planner's kernels compiled ahead of time (numba's pycc, which needs a C compiler; about a
# minute): a process then plans without importing numba. A no-op when the module for this source
# exists. Without it (no compiler, or a kernel edited since) numba compiles them just in time,
# into its cache: slower to start, the same plans (the packaging test insists on the build).
kernels: $(STAMP)
	@$(BIN)/python -m planner kernels build || \
	  echo "make: the kernels were not compiled ahead of time (see above); numba compiles them on first use"

run: $(STAMP) kernels
	@echo "ocqs: page and API on http://$${OCQS_HOST:-127.0.0.1}:$${OCQS_PORT:-8000}/ (docs at /docs)," \
	      "viewer on port $${OCQS_VIEWER_PORT:-8080}; Ctrl-C stops"
	OCQS_VIEWER=$${OCQS_VIEWER:-true} exec $(BIN)/ocqs serve

# The browser tests drive Debian's chromium (never a browser downloaded by a test tool).
chromium:
	@if [ -x $(CHROMIUM) ]; then exit 0; fi; \
	if [ "$$(id -u)" -eq 0 ]; then \
	  echo "make test: installing Debian's chromium (the browser tests drive $(CHROMIUM))"; \
	  export DEBIAN_FRONTEND=noninteractive; \
	  apt-get update -q && apt-get install -y -q chromium; \
	else \
	  echo "make test: the browser tests need Debian's chromium at $(CHROMIUM), and it is missing."; \
	  echo "           Install it once as root, then run make test again:"; \
	  echo "               sudo apt-get update && sudo apt-get install -y chromium"; \
	  exit 1; \
	fi

# The Redis store's tests start Debian's redis-server on a free port (never a mock of it).
redis:
	@if [ -x $(REDIS) ]; then exit 0; fi; \
	if [ "$$(id -u)" -eq 0 ]; then \
	  echo "make test: installing Debian's redis-server (the Redis store's tests start $(REDIS))"; \
	  export DEBIAN_FRONTEND=noninteractive; \
	  apt-get update -q && apt-get install -y -q redis-server; \
	else \
	  echo "make test: the Redis store's tests need Debian's redis-server at $(REDIS), and it is missing."; \
	  echo "           Install it once as root, then run make test again:"; \
	  echo "               sudo apt-get update && sudo apt-get install -y redis-server"; \
	  exit 1; \
	fi

# requirements.lock: the exact versions every install uses (make, the Dockerfile). Refresh it
# after changing a dependency in pyproject.toml: `make lock` (the fewest changes that satisfy
# it; `make lock LOCK_ARGS=--upgrade` moves every pin to the newest allowed), then commit it.
lock:
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	@$(BIN)/python -m pip install --quiet '$(PIP_TOOLS)'
	$(BIN)/pip-compile --quiet --strip-extras --no-emit-index-url --no-emit-find-links \
	  --extra $(EXTRAS) $(LOCK_ARGS) --output-file requirements.lock pyproject.toml

# make test fails, saying so, when pyproject.toml asks for what the lock does not pin.
lock-check: $(STAMP)
	@$(BIN)/python scripts/check_lock.py

# The architecture's contracts (import-linter, pyproject.toml) and the linter (ruff).
lint: $(STAMP)
	$(BIN)/lint-imports
	$(BIN)/ruff check .

# pytest exits 5 when it collected no test: that is a failure here, never a silent pass.
test: lock-check $(STAMP) kernels chromium redis lint
	@$(BIN)/python -m pytest $(PYTEST_ARGS); rc=$$?; \
	if [ $$rc -eq 5 ]; then echo "make test: pytest collected no tests (exit 5): failing"; fi; \
	exit $$rc

clean:
	rm -rf $(VENV) build dist *.egg-info planner/_kernels_*
