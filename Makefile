# dcomm: make help lists the targets.
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
export WANDB_MODE ?= offline

.DEFAULT_GOAL := help
.PHONY: help install run test test-slow bench sweep-levels sweep-penalty grid clean

help: ## list the targets
	@grep -E '^[a-z-]+:.*## ' $(MAKEFILE_LIST) | awk -F':.*## ' '{printf "  make %-14s %s\n", $$1, $$2}'

$(STAMP): pyproject.toml
	python3 -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[dev]'
	$(PY) -m pip install -q --no-deps hydra-optuna-sweeper==1.3.0
	@touch $(STAMP)

install: $(STAMP) ## create .venv and install dcomm with its dev extra

run: $(STAMP) ## train the default experiment (discrete channel, M=16, Cora)
	$(VENV)/bin/dcomm $(ARGS)

test: $(STAMP) ## run the default test suite (excludes slow tests)
	$(PY) -m pytest -q

test-slow: $(STAMP) ## run the slow end-to-end tests only
	$(PY) -m pytest -q -m slow

bench: $(STAMP) ## benchmarks: channel GAT vs GATConv, channel cost per 1M elements, grid env vs plain torch
	$(PY) -m dcomm.bench
	$(PY) -m dcomm.bench.rl

sweep-levels: $(STAMP) ## thesis Table 2 sweep (real and M in 16,8,4,2; 5 seeds)
	$(VENV)/bin/dcomm experiment=cora_levels

sweep-penalty: $(STAMP) ## thesis Table 3 sweep (M in 16,8 x lambda; real 8 and 1; 5 seeds)
	$(VENV)/bin/dcomm experiment=cora_penalty

grid: $(STAMP) ## train the two-robot gridworld with discrete messages (M=16 x 10)
	$(VENV)/bin/dcomm task=gridnav channel=discrete channel.levels=16 $(ARGS)

clean: ## remove runs and sweeps under outputs/ (keeps the data cache)
	rm -rf outputs/runs outputs/sweeps
