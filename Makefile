# dcomm: make help lists the targets.
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
DCOMM := $(VENV)/bin/dcomm
REPORT := $(VENV)/bin/dcomm-report
# wandb is offline unless logger.mode=online (dcomm sets WANDB_MODE=offline when it is unset)

.DEFAULT_GOAL := help
.PHONY: help install run test test-slow bench sweep-levels sweep-penalty sweep-wire sweep-optuna grid grid-channels \
	grid-capacity report results resume tensorboard reproduce reproduce-quick clean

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
	$(DCOMM) $(ARGS)

test: $(STAMP) ## run the default test suite (excludes slow tests), two workers (pytest-xdist), a test file per worker
	$(PY) -m pytest -q -n 2 --dist loadfile

test-slow: $(STAMP) ## run the slow end-to-end tests only
	$(PY) -m pytest -q -m slow

bench: $(STAMP) ## benchmarks: channel GAT vs GATConv, channel cost, grid env vs plain torch, gridnav training, TorchRL vs plain-torch A2C, joblib vs local sweep, graph layers at scale vs PyG
	$(PY) -m dcomm.bench
	$(PY) -m dcomm.bench.rl
	$(PY) -m dcomm.bench.a2c
	$(PY) -m dcomm.bench.sweep
	$(PY) -m dcomm.bench.graphs

sweep-levels: $(STAMP) ## thesis Table 2 sweep (real and M in 16,8,4,2; 5 seeds)
	$(DCOMM) experiment=cora_levels $(ARGS)

sweep-penalty: $(STAMP) ## thesis Table 3 sweep (M in 16,8 x lambda; real 8 and 1; 5 seeds)
	$(DCOMM) experiment=cora_penalty $(ARGS)

sweep-wire: $(STAMP) ## entropy-coded wire bits: arm=wire_best and variants vs real (5 seeds)
	$(DCOMM) experiment=cora_wire launcher=joblib train.threads=1 $(ARGS)

sweep-optuna: $(STAMP) ## multi-objective Optuna search over log-lambda and M (val acc vs bits per edge)
	$(DCOMM) experiment=cora_optuna launcher=joblib train.threads=1 $(ARGS)

grid: $(STAMP) ## train the two-robot gridworld with discrete messages (M=16 x 10)
	$(DCOMM) task=gridnav channel=discrete channel.levels=16 $(ARGS)

grid-channels: $(STAMP) ## thesis Fig. 3 on the grid: real, M=16, RCL 40 bits, gumbel, none; 3 seeds
	$(DCOMM) experiment=grid_channels launcher=joblib train.threads=1 $(ARGS)

grid-capacity: $(STAMP) ## thesis Fig. 4 on the grid: levels x message length; 3 seeds
	$(DCOMM) experiment=grid_capacity launcher=joblib train.threads=1 $(ARGS)

report: $(STAMP) ## tables and figures of a sweep or run: make report SWEEP=outputs/sweeps/cora_levels
	$(REPORT) $(or $(SWEEP),outputs/sweeps)

resume: $(STAMP) ## continue the newest interrupted run of the same overrides: make resume ARGS="seed=1"
	$(DCOMM) resume=true $(ARGS)

tensorboard: $(STAMP) ## serve runs logged with logger=tensorboard on 127.0.0.1:6006
	$(VENV)/bin/tensorboard --logdir outputs --host 127.0.0.1 --port 6006

# Every thesis preset at full scale, two jobs at a time (joblib), then one report over all sweeps.
# Relaunching skips finished jobs and resumes interrupted ones; the result pages list what each took (docs/results/).
reproduce: $(STAMP) ## all thesis presets at full scale (hours), then dcomm-report outputs/sweeps
	$(DCOMM) experiment=cora_levels launcher=joblib train.threads=1
	$(DCOMM) experiment=cora_penalty launcher=joblib train.threads=1
	$(DCOMM) experiment=grid_channels launcher=joblib train.threads=1
	$(DCOMM) experiment=grid_capacity launcher=joblib train.threads=1
	$(REPORT) outputs/sweeps

results: $(STAMP) ## a results page per sweep under outputs/sweeps/ into docs/results/<sweep>/ (dcomm-report)
	@for d in outputs/sweeps/*/; do n=$$(basename $$d); $(REPORT) $$d --out docs/results/$$n --title "$$n" || exit 1; done

# The same presets cut down (fewer seeds and arms, short training, a 5x5 grid) into outputs/quick/.
QUICK := launcher=joblib train.threads=1 logger=csv
QUICK_CORA := $(QUICK) train.epochs=60 train.patience=0 train.log_every=0
QUICK_GRID := $(QUICK) env.size=5 env.num_envs=64 env.max_steps=20 train.env_steps=150000 train.eval_every=10240
reproduce-quick: $(STAMP) ## the same presets at a small scale (minutes), then their report
	$(DCOMM) experiment=cora_levels $(QUICK_CORA) hydra.sweep.dir=outputs/quick/cora_levels \
	  'hydra.sweeper.params.seed="range(2)"'
	$(DCOMM) experiment=cora_penalty $(QUICK_CORA) loss.delay=20 loss.ramp=20 hydra.sweep.dir=outputs/quick/cora_penalty \
	  'hydra.sweeper.arms=["channel=discrete channel.levels=8 loss.lam=0,0.3,1","channel=real"]' \
	  'hydra.sweeper.params.seed="range(1)"'
	$(DCOMM) experiment=grid_channels $(QUICK_GRID) hydra.sweep.dir=outputs/quick/grid_channels \
	  'hydra.sweeper.params.seed="range(1)"'
	$(REPORT) outputs/quick

clean: ## remove runs and sweeps under outputs/ (keeps the data cache)
	rm -rf outputs/runs outputs/sweeps outputs/quick
