# jumpcli: every target creates the virtual environment and installs the project when needed.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
DEMO   ?= backflip

.DEFAULT_GOAL := help
.PHONY: help install demo eval test wheel-check bench clean

help: ## List the targets
	@grep -E '^[a-z][a-zA-Z_-]*:.*## ' $(MAKEFILE_LIST) | awk 'BEGIN{FS=":.*## "}{printf "  make %-12s %s\n", $$1, $$2}'

$(STAMP): pyproject.toml Makefile
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test,plot,dask]'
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

bench: $(STAMP) ## Measure planning speed on every bundled motion; writes BENCHMARKS.md and benchmarks/
	$(BIN)/jumpcli bench

clean: ## Remove the virtual environment and run outputs
	rm -rf $(VENV) runs build *.egg-info
