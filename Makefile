# amplan — set-up and main jobs. `make demo` and `make test` work on a fresh machine.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: install test demo clean plants bench compare fuzz mutation

install: $(STAMP)

# Reinstall only when the lock file or the project metadata changed.
$(STAMP): requirements.lock pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --disable-pip-version-check -r requirements.lock
	$(BIN)/python -m pip install -q --disable-pip-version-check --no-deps --no-build-isolation -e .
	touch $(STAMP)

test: install
	$(BIN)/python -m pytest

demo: install
	$(BIN)/amplan plan tasks/recon_4dof.yaml -o outputs

plants: install
	for f in plants/*.yaml; do $(BIN)/amplan plant build $$f || exit 1; done

# Issue 7 benchmarks: planning time vs TOPPRA, durations vs TOPPRA's bound, scaling, --jobs,
# co-simulation speed, peak memory -> outputs/bench/bench.json and a table (a few minutes).
bench: install
	$(BIN)/python benchmarks/run.py -o outputs/bench

# The paper's Fig. 4 comparison: flatness (FF none/velocity/full) vs the Ruckig waypoint baseline.
compare: install
	$(BIN)/amplan feedforward-study tasks/recon_4dof.yaml -o outputs/compare

# Property-based fuzzing (tests/test_fuzz.py) with ≥ 2,000 examples per property; `make test`
# runs the same properties with the small "ci" profile.
fuzz: install
	AMPLAN_FUZZ_PROFILE=fuzz $(BIN)/python -m pytest tests/test_fuzz.py --hypothesis-show-statistics

# Mutation testing of the core modules (mutmut; README "Testing"): all of them, or MODULES="junit
# compare" (keys in tests/mutation.py); BUDGET=seconds per module (default 900: each module's
# first run fits it on two cores; later runs go on from mutmut's cache in mutants/<module>/).
# Not part of `make test`.
BUDGET ?= 900
mutation: install
	$(BIN)/python tests/mutation.py $(MODULES) --budget $(BUDGET)

clean:
	rm -rf $(VENV) outputs plants/build build *.egg-info .pytest_cache mutants
