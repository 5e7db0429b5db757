# Everything runs in a local virtual environment (.venv) made from the machine's python3.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
FMUS := build/fmus/XYStage.fmu build/fmus/AdaptiveFuzzyController.fmu build/fmus/TrajectoryGenerator.fmu build/fmus/PidController.fmu
SLAVE_SOURCES := $(wildcard fmus/*.py) fmus/fmi2_guard.c $(wildcard cosim/models/*.py) cosim/fmu_build.py cosim/fmu_guard.py

.PHONY: demo test test-fast mutants report bench fmus clean

$(STAMP): pyproject.toml setup.py cosim/master/kernel/step_block.c
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test,tools,dask]'
	touch $(STAMP)

$(FMUS) &: $(STAMP) $(SLAVE_SOURCES)
	$(BIN)/cosim build-fmus

fmus: $(FMUS)

# the paper's circle under both readings of the gains (as printed, and as exchanged), two cases at once
demo: $(FMUS)
	$(BIN)/cosim run scenarios/paper_circle.yaml scenarios/paper_circle_gains_swapped.yaml --out results/demo

# planted bugs that the suite must catch (about 2 minutes): tests/mutants.py
mutants: $(FMUS)
	$(BIN)/python tests/mutants.py

report: $(FMUS)
	$(BIN)/cosim report --out results/report

# bench/supervision.py, bench/floor.py, bench/slaves.py and bench/python_steps.py pin themselves to core 1 (they
# re-execute themselves under taskset)
bench: $(FMUS)
	$(BIN)/python bench/stepping.py
	$(BIN)/python bench/supervision.py
	$(BIN)/python bench/floor.py
	$(BIN)/python bench/studies.py
	$(BIN)/python bench/slaves.py
	$(BIN)/python bench/dask_studies.py
	$(BIN)/python bench/python_steps.py

# on every core (pytest-xdist), a test file per worker at a time, so that a file's module fixtures are made once;
# the longest files first (tests/conftest.py: LONGEST_FIRST), not in xdist's default order (by number of tests)
test: $(FMUS)
	$(BIN)/python -m pytest -n auto --dist loadfile --no-loadscope-reorder

# the tests that take under 2 s each (under a minute in all): `make test` runs every one
test-fast: $(FMUS)
	$(BIN)/python -m pytest -m "not slow" -q

clean:
	rm -rf build results .pytest_cache
