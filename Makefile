# One entry point per task. Every target bootstraps .venv from the pinned lock files first.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
export PYTHONDONTWRITEBYTECODE := 1

.PHONY: serve test test-csharp check fmt openapi static lock bench soak gallery clean

$(STAMP): requirements/dev.lock pyproject.toml clients/python/pyproject.toml
	@$(PYTHON) -c 'import sys; sys.exit(0 if sys.version_info >= (3, 11) else "asymface needs Python 3.11 or newer, found " + sys.version.split()[0])'
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	# --require-hashes: every file is checked against the lock's hashes, and a dependency the lock lacks fails.
	$(BIN)/python -m pip install --quiet --disable-pip-version-check --require-hashes -r requirements/dev.lock
	# --no-build-isolation: setuptools and wheel come pinned from the lock, not fresh from the index.
	$(BIN)/python -m pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation -e .
	$(BIN)/python -m pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation -e clients/python
	touch $(STAMP)

$(VENV): $(STAMP)

serve: $(STAMP)
	$(BIN)/asymface serve

test: $(STAMP)
	$(BIN)/python -m pytest $(PYTEST_ARGS)

# The C# client's NUnit suite on Mono (clients/csharp/test.sh builds it, then starts a service of its own).
test-csharp: $(STAMP)
	ASYMFACE_PYTHON=$(abspath $(BIN)/python) clients/csharp/test.sh

check: $(STAMP)
	$(BIN)/ruff check service clients/python tests bench examples
	$(BIN)/ruff format --check service clients/python tests bench examples
	$(BIN)/mypy service/asymface
	$(BIN)/mypy --strict clients/python/src
	$(BIN)/mypy tests bench
	node --check clients/js/asymface.js

fmt: $(STAMP)
	$(BIN)/ruff format service clients/python tests bench examples
	$(BIN)/ruff check --fix service clients/python tests bench examples

openapi: $(STAMP)
	$(BIN)/asymface openapi openapi/openapi.json
	$(BIN)/python -m asymface.api.streamdoc openapi/stream.schema.json

# One JS client: service/asymface/static/asymface.js, inside the package so that the editor, wheels and the
# Docker image serve it; clients/js/asymface.js is a relative link to it (tests/test_static.py checks).
# An editor that replaced the link with a file keeps its edit: that file becomes the source.
static:
	test -L clients/js/asymface.js || mv clients/js/asymface.js service/asymface/static/asymface.js
	ln -sfn ../../service/asymface/static/asymface.js clients/js/asymface.js

# The locks from pyproject.toml (both packages, every extra, the dev group), a hash on every line: uv keeps
# each pin that still fits; LOCK_ARGS=--upgrade (or --upgrade-package NAME) moves them. Flat pins for
# CPython 3.11 on Linux (CI, Docker); runtime.lock is the service and its extras at dev.lock's versions.
# tests/test_packaging.py checks both against pyproject.toml, offline.
UV_COMPILE = $(BIN)/uv pip compile --quiet --generate-hashes --custom-compile-command "make lock" \
	--python-version 3.11 --python-platform linux $(LOCK_ARGS)

lock: $(STAMP)
	$(UV_COMPILE) pyproject.toml clients/python/pyproject.toml --all-extras --group pyproject.toml:dev \
		-o requirements/dev.lock
	$(UV_COMPILE) pyproject.toml --extra redis --extra osc -c requirements/dev.lock -o requirements/runtime.lock

bench: $(STAMP)
	$(BIN)/python bench/run.py $(BENCH_ARGS)
	$(BIN)/python bench/crowd.py --scaling $(CROWD_BENCH_ARGS)
	$(BIN)/python bench/stream.py $(STREAM_BENCH_ARGS)
	$(BIN)/python bench/client.py $(CLIENT_BENCH_ARGS)

soak: $(STAMP)
	$(BIN)/python bench/soak.py $(SOAK_ARGS)

gallery: $(STAMP)
	$(BIN)/python -m asymface.gallery docs/gallery

clean:
	rm -rf $(VENV) .pytest_cache .mypy_cache .ruff_cache .hypothesis
