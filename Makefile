# jumpcli: every target creates the virtual environment and installs the project when needed.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
DEMO   ?= backflip

.DEFAULT_GOAL := help
CI_OUT ?= runs/ci
# The CI job of docs/ci.md: the bundled smoke sweep under VBOC, open loop and the example plugin controller.
CI_BATCH := $(BIN)/jumpcli batch smoke --controllers vboc,open-loop,pd-com
BASELINE := benchmarks/baselines/smoke.jsonl
EXAMPLE_STAMP := $(VENV)/.example-installed

.PHONY: help install demo eval test wheel-check ci-eval baseline bench clean

help: ## List the targets
	@grep -E '^[a-z][a-zA-Z_-]*:.*## ' $(MAKEFILE_LIST) | awk 'BEGIN{FS=":.*## "}{printf "  make %-12s %s\n", $$1, $$2}'

$(STAMP): pyproject.toml Makefile
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test,plot,dask]'
	@# The editable install leaves jumpcli's bytecode to its first import, which writes none where
	@# PYTHONDONTWRITEBYTECODE is set: every process would compile the package again (~0.2 s a command).
	$(BIN)/python -m compileall -q jumpcli
	@touch $(STAMP)

install: $(STAMP) ## Create .venv and install jumpcli with its test, plot and dask extras

demo: $(STAMP) ## Plan the bundled backflip, track it (VBOC and open loop), write runs/<motion>/report.rrd (DEMO=<motion>)
	$(BIN)/jumpcli plan $(DEMO)
	@# Exit 8 is a jump that failed (its rollout is written): the demo goes on to report it.
	$(BIN)/jumpcli track runs/$(DEMO) --controller vboc || test $$? -eq 8
	$(BIN)/jumpcli track runs/$(DEMO) --controller open-loop || test $$? -eq 8
	$(BIN)/jumpcli report runs/$(DEMO)

eval: $(STAMP) ## The paper's 40-jump study, both controllers: summary beside the paper's, docs/paper_study.png
	rm -f runs/eval/paper_study.jsonl
	$(BIN)/jumpcli batch paper_study -o runs/eval/paper_study.jsonl --figure docs/paper_study.png --compare-paper

test: $(STAMP) ## Run the test suite
	$(BIN)/python -m pytest

wheel-check: $(STAMP) ## Build the wheel, install it in a fresh venv, run it from an empty folder (CI runs this after test)
	.ci/wheel-check

# The example controller package (its entry point pd-com), installed as a team would install its own.
$(EXAMPLE_STAMP): $(STAMP) examples/pd_com_controller/pyproject.toml
	$(BIN)/python -m pip install --quiet --no-deps --no-build-isolation -e examples/pd_com_controller
	@touch $(EXAMPLE_STAMP)

ci-eval: $(EXAMPLE_STAMP) ## docs/ci.md's job: smoke sweep (vboc, open-loop, the example pd-com) against benchmarks/baselines/smoke.jsonl; JUnit, Markdown, figure in runs/ci/
	$(CI_BATCH) -o $(CI_OUT)/smoke.jsonl --overwrite --baseline $(BASELINE) --max-regression 1 \
		--junit $(CI_OUT)/junit.xml --summary-md $(CI_OUT)/summary.md --figure $(CI_OUT)/smoke.png

baseline: $(EXAMPLE_STAMP) ## Store a fresh run of ci-eval's sweep as its baseline, benchmarks/baselines/smoke.jsonl (when results change on purpose)
	$(CI_BATCH) -o $(BASELINE) --overwrite

bench: $(STAMP) ## Measure planning speed on every bundled motion; writes BENCHMARKS.md and benchmarks/
	@# Bytecode for every edited module first: under PYTHONDONTWRITEBYTECODE a stale .pyc is compiled again by
	@# every process, and the fresh-process timings would measure that compilation.
	$(BIN)/python -m compileall -q jumpcli
	$(BIN)/jumpcli bench

clean: ## Remove the virtual environment and run outputs
	rm -rf $(VENV) runs build *.egg-info
