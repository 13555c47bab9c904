# herdctl make targets. Every target but help and clean depends on the virtual environment, so each works as
# the first command on a fresh clone. `make help` lists them.
#
# Variables: ARGS="key=value ..." adds overrides (train, train-smoke, sweep-smoke, eval, faults), e.g.
#   make eval ARGS="eval.episodes=10 eval.drone_counts=[4,8]"
# RUN=<run folder> picks the run to evaluate, RUNS="<folders>" the runs, evaluations or sweeps to report on.
PYTHON ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
HERDCTL := $(BIN)/herdctl
ARGS ?=
RUN ?=
RUNS ?=

# The newest completed training run's folder; on a fresh clone, with none yet, the smoke experiment trains
# first (its output goes to stderr, so that only the folder is captured).
NEWEST_RUN = $(HERDCTL) runs latest --kind train --status completed 2>/dev/null || { \
	echo "make: no completed training run under runs/ yet: training the smoke experiment first" >&2; \
	$(HERDCTL) train +experiment=smoke >&2 && $(HERDCTL) runs latest --kind train --status completed; }

.DEFAULT_GOAL := help
.PHONY: help setup test faults lint bench train train-smoke sweep-smoke eval report benchmark benchmark-2h benchmark-short benchmark-variants benchmark-smoke clean

help: ## list the targets
	@echo "make targets (each creates .venv on first use):"
	@grep -E '^[a-z-]+:.*## ' $(MAKEFILE_LIST) | awk 'BEGIN {FS = ":.*## "} {printf "  %-12s %s\n", $$1, $$2}'
	@echo 'variables: ARGS="key=value ..." (train, train-smoke, sweep-smoke, eval), RUN=<run folder> (eval),'
	@echo '           RUNS="<folders>" (report)'

setup: $(STAMP) ## create .venv and install herdctl with its dev extras

$(STAMP): pyproject.toml
	@command -v $(PYTHON) >/dev/null 2>&1 || { echo "error: $(PYTHON) not found (herdctl needs Python >= 3.11)"; exit 1; }
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	# torch first and pinned, so that nothing later pulls a CUDA build.
	$(BIN)/pip install --quiet torch==2.13.0
	$(BIN)/pip install --quiet -e '.[dev]'
	# numba's compiled loops into its on-disk cache, so that the first training shows its ETA in seconds.
	$(BIN)/herdctl env warmup
	@touch $(STAMP)

test: $(STAMP) ## run the test suite (includes a tiny sweep through joblib and submitit_local)
	$(BIN)/pytest

faults: $(STAMP) ## kill -9 a smoke training at 20 random moments, resume each, compare with an uninterrupted run
	$(BIN)/python tests/fault_campaign.py --kills 20 $(ARGS)

lint: $(STAMP) ## ruff check and format check
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

bench: $(STAMP) ## run every benchmark and print its table
	$(BIN)/python benchmarks/run_all.py

train: $(STAMP) ## train on the default config (herdctl's ring setup, the whole curriculum; +experiment=paper: the paper's)
	$(HERDCTL) train $(ARGS)

train-smoke: $(STAMP) ## train the smoke experiment: the whole curriculum in about a minute
	$(HERDCTL) train +experiment=smoke $(ARGS)

sweep-smoke: $(STAMP) ## sweep the smoke experiment over seed=0,1 (joblib: as many jobs at once as cores)
	$(HERDCTL) train -m +experiment=smoke seed=0,1 algo.torch_threads=1 $(ARGS)

eval: $(STAMP) ## evaluate the newest completed training run's final checkpoint (or RUN=<run folder>)
	@run="$(RUN)"; \
	if [ -z "$$run" ]; then run=$$($(NEWEST_RUN)) || exit $$?; fi; \
	echo "$(HERDCTL) eval run=$$run $(ARGS)"; \
	$(HERDCTL) eval run=$$run $(ARGS)

report: $(STAMP) ## report on the newest completed training run and its newest evaluation (or RUNS=...)
	@runs="$(RUNS)"; \
	if [ -z "$$runs" ]; then \
		runs=$$($(NEWEST_RUN)) || exit $$?; \
		runs="$$runs $$($(HERDCTL) runs latest --root $$runs/evals --kind eval --status completed 2>/dev/null)"; \
	fi; \
	echo "$(HERDCTL) report $$runs"; \
	$(HERDCTL) report $$runs

benchmark: $(STAMP) ## the results benchmark (conf/benchmark/paper_table.yaml): trains, evaluates, writes results/
	$(HERDCTL) benchmark paper_table $(ARGS)

benchmark-2h: $(STAMP) ## the same table at 12 M agent-steps a setup, the full protocol (within 2 hours on 2 cores)
	$(HERDCTL) benchmark paper_table_2h $(ARGS)

benchmark-short: $(STAMP) ## the same table at 1/24 of the budget, 6 episodes a count (about an hour on 2 cores)
	$(HERDCTL) benchmark paper_table_short $(ARGS)

benchmark-variants: $(STAMP) ## every cattle preset for rl (3 seeds), CBF and Strombom (conf/benchmark/variants.yaml; hours)
	$(HERDCTL) benchmark variants $(ARGS)

benchmark-smoke: $(STAMP) ## every step of a benchmark at a tiny size (conf/benchmark/smoke.yaml), to /tmp
	$(HERDCTL) benchmark smoke --root $${TMPDIR:-/tmp}/herdctl-benchmark-smoke/runs \
		--results $${TMPDIR:-/tmp}/herdctl-benchmark-smoke/results $(ARGS)

clean: ## remove .venv and tool caches (runs/ is kept)
	rm -rf $(VENV) .pytest_cache .ruff_cache
