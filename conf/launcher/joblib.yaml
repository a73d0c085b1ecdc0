# @package _global_
# Sweep jobs in parallel worker processes on this machine (hydra-joblib-launcher, loky backend).
# Each Cora job uses train.threads torch threads: keep n_jobs x train.threads <= the cores.
defaults:
  - override /hydra/launcher: joblib
hydra:
  launcher:
    n_jobs: 2           # jobs at once (-1: one per CPU core); this machine has 2 cores
