# jaxprint: `make demo` runs the main job on the bundled example, `make test` runs the test suite.
# Both create the virtual environment in .venv on first use (Python 3.11+ as `python3`).
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.jaxprint-installed
# pytest-xdist workers (one per core; each test file stays in one worker, so module fixtures are built once)
TEST_WORKERS ?= auto
PYTEST := $(BIN)/python -m pytest -q -n $(TEST_WORKERS) --dist loadfile

.PHONY: setup demo test test-fast bench lint clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $(STAMP)

setup: $(STAMP)

demo: $(STAMP)
	$(BIN)/jaxprint demo --output demo-output --force

test: $(STAMP)
	$(PYTEST)

# the developer's loop: every module, without the long validations (marked `slow`); under 4 minutes on 2 cores
test-fast: $(STAMP)
	$(PYTEST) -m "not slow"

bench: $(STAMP)
	$(BIN)/jaxprint bench

lint: $(STAMP)
	$(BIN)/ruff check jaxprint tests benchmarks

clean:
	rm -rf $(VENV) demo-output .pytest_cache
