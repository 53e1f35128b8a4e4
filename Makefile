# Everything a fresh machine needs: `make demo` runs the reference mission, `make test` the tests.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo sim check test lint bench batch-bench clean

$(STAMP): pyproject.toml
	$(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q -e '.[test,report,dask]'
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/ringfence run configs/paper.toml --run-dir runs/demo --summary-json runs/demo/summary.json
	$(BIN)/ringfence report runs/demo

sim: $(STAMP)
	$(BIN)/ringfence sim configs/paper.toml --summary-json runs/sim/summary.json --metrics runs/sim/metrics.csv

lint: $(STAMP)
	$(BIN)/ruff check .

# the fast lane: ruff and the unit tests (no whole-system run), a few minutes
check: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/python -m pytest -q tests/unit

# everything: ruff, the unit tests, then the whole-system runs (tests/system)
test: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/python -m pytest -q --durations=15

bench: $(STAMP)
	$(BIN)/python bench/bench_dimt.py
	$(BIN)/python bench/bench_planner.py

# the headline success rates (bench/batch.toml: 13 maps x 4 fault schedules x 50 seeds, in
# process; resumable: stop it and run it again), report in runs/batch-headline/report.md
batch-bench: $(STAMP)
	$(BIN)/ringfence batch bench/batch.toml --out runs/batch-headline $(BATCH_ARGS)

clean:
	rm -rf $(VENV) runs .pytest_cache
