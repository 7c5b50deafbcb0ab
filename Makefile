# omnifault: `make run` runs the main job, `make test` runs ruff, mypy, the import layers and the
# test suite.
# Both create .venv when it is missing and install the package with its pinned dependencies.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
EXTRAS := dev,mujoco,dask,video,bench,logs

.PHONY: run test install bench lint clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

$(STAMP): $(BIN)/python pyproject.toml
	$(BIN)/python -m pip install --quiet -e ".[$(EXTRAS)]"
	touch $(STAMP)

install: $(STAMP)

run: $(STAMP)
	$(BIN)/omnifault reproduce-paper --out out/

test: $(STAMP)
	$(BIN)/ruff check src tests benchmarks
	$(BIN)/mypy src/omnifault
	$(BIN)/lint-imports
	MPLBACKEND=Agg $(BIN)/python -m pytest -q

lint: $(STAMP)
	$(BIN)/ruff check src tests benchmarks
	$(BIN)/mypy src/omnifault
	$(BIN)/lint-imports

bench: $(STAMP)
	$(BIN)/python benchmarks/nmpc.py
	$(BIN)/python benchmarks/fdi.py
	$(BIN)/python benchmarks/mission.py
	$(BIN)/python benchmarks/campaign.py
	$(BIN)/python benchmarks/mujoco_validation.py
	$(BIN)/python benchmarks/mujoco_missions.py
	$(BIN)/python benchmarks/mujoco_rollers.py
	$(BIN)/python benchmarks/robustness.py
	$(BIN)/python benchmarks/mcap_overhead.py --libraries

clean:
	rm -rf $(VENV) out build *.egg-info
