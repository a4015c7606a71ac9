# Newcomers: `make demo` (the main job) and `make test`. Everything installs itself into .venv.
PY ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
# extras to install: `make install EXTRAS=test,gpu` on an NVIDIA GPU machine (after `make clean`)
EXTRAS ?= test

.PHONY: install lint test test-fast demo plan-demo report bench clean

$(STAMP): pyproject.toml constraints.txt
	@command -v $(PY) >/dev/null 2>&1 || { echo "error: $(PY) not found; Python 3.11 is required (set PY=...)"; exit 2; }
	@echo "installing into $(VENV) (log: $(VENV)/install.log)"
	@$(PY) -m venv $(VENV)
	@{ $(BIN)/pip install -q --upgrade pip && $(BIN)/pip install -q -c constraints.txt -e ".[$(EXTRAS)]"; } \
		> $(VENV)/install.log 2>&1 || { cat $(VENV)/install.log; echo "error: install failed (log above)"; exit 2; }
	@touch $(STAMP)

install: $(STAMP)

# one xdist worker more than cores: the multi-process sweep tests wait on their subprocesses
TEST_WORKERS ?= $(shell echo $$(( $$(nproc) + 1 )))

# ruff (lint and format) and mypy (types), configured in pyproject.toml; .ci/run runs it before the tests
lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy

# Bytecode of the project's sources, written once: every process a test starts reads it instead of
# compiling them again (a machine with PYTHONDONTWRITEBYTECODE set would compile them in each).
PYC := PYTHONDONTWRITEBYTECODE= $(BIN)/python -m compileall -q agents sweeper db studies analysis tests >/dev/null

# longest work units first (tests/schedule.py), in that order: xdist would reorder them by test count
test: $(STAMP)
	@$(PYC)
	MPLBACKEND=Agg $(BIN)/python -m pytest -n $(TEST_WORKERS) --dist loadgroup --no-loadscope-reorder --durations=15

# the unit tests alone (tests/conftest.py, --fast): no slow or integration test, no process started
test-fast: $(STAMP)
	@$(PYC)
	MPLBACKEND=Agg $(BIN)/python -m pytest --fast -n $$(nproc) --durations=10

# The demo: the whole protocol (baseline TPE -> frozen base -> 3 outer grids -> finals) at the demo
# budget on one task of each suite (MinAtar breakout, Jumanji maze, Brax hopper) in the default
# storage (data/sweeps.db), then the report. The demo fixes the four shape settings and trains one
# grid point (4 agents) per job, so every job of a task shares one compiled program (TPE searches
# the 7 float hyperparameters); the paper-scale run searches all 11 (`--preset paper`). One
# training process per core (`--workers auto`).
DEMO_TASKS := breakout maze hopper
DEMO_SETS := --set num_envs=64 --set rollout_length=16 --set num_epochs=4 --set num_minibatches=4
DEMO_FLAGS := --preset demo --workers auto --chunk 1 $(DEMO_SETS)

demo: $(STAMP)
	@for task in $(DEMO_TASKS); do $(BIN)/sweeper pipeline --task $$task $(DEMO_FLAGS) || exit $$?; done
	$(BIN)/sweeper report --out reports --reps 1000
	@echo "demo done: open reports/index.html (figures in reports/figures/, tables beside it)"

plan-demo: $(STAMP)
	@for task in $(DEMO_TASKS); do $(BIN)/sweeper plan --task $$task $(DEMO_FLAGS) || exit $$?; done

report: $(STAMP)
	$(BIN)/sweeper report --out reports

bench: $(STAMP)
	$(BIN)/python benchmarks/throughput.py
	$(BIN)/python benchmarks/env_throughput.py
	$(BIN)/python benchmarks/task_throughput.py
	$(BIN)/python benchmarks/learning.py --tasks hopper breakout game_2048 snake --timesteps 1000000 --evals 10 --out benchmarks/results/learning

clean:
	rm -rf $(VENV) build *.egg-info
