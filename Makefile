# dem-cosim developer commands. Only Python 3.11 is needed on the machine.
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed-stamp
# The PSM twin: one actuator-unit carries the parcel past 3.0 m (10 s simulated, ~70 s wall).
DEMO   ?= scenarios/psm_single_actuation.yaml

.PHONY: venv demo test test-all bench lint fmus clean

venv: $(STAMP)

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e '.[dev]'
	touch $(STAMP)

fmus: venv
	$(BIN)/cosim build-fmus

demo: venv
	$(BIN)/cosim run $(DEMO)

test: venv
	$(BIN)/python -m pytest -q -m "not slow"

test-all: venv
	$(BIN)/python -m pytest -q

bench: venv
	@for b in benchmarks/*.py; do echo "== $$b"; $(BIN)/python $$b || exit 1; done

lint: venv
	$(BIN)/ruff check .

clean:
	rm -rf $(VENV) fmu/build results .pytest_cache
