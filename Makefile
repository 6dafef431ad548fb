# craft-ros: `make demo` runs the main job, `make test` runs the suite.
PY ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: install test test-fast demo lint bench clean

install: $(STAMP)

INTERFACES := $(wildcard interfaces/*/package.xml interfaces/*/CMakeLists.txt interfaces/*/msg/* \
	interfaces/*/action/* interfaces/*/srv/* interfaces/cmake/* interfaces/build.sh)

# The Python packages, then the robot interfaces with no wheel built into the venv (about 1.5 min).
$(STAMP): pyproject.toml $(INTERFACES)
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/pip install --upgrade pip setuptools wheel
	$(BIN)/pip install -e '.[dev,ray,viewer,interfaces]'
	interfaces/build.sh $(VENV)
	touch $(STAMP)

test: $(STAMP)
	$(BIN)/python -m pytest -q $(PYTEST_ARGS)

test-fast: $(STAMP)
	$(BIN)/python -m pytest -q -m "not graph" $(PYTEST_ARGS)

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/mypy

demo: $(STAMP)
	$(BIN)/craft demo --out bags/demo

bench: $(STAMP)
	$(BIN)/craft bench sim --out bags/bench

clean:
	rm -rf $(VENV) build *.egg-info
