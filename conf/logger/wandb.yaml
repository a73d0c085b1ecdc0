# TorchRL's CSVLogger (always, <run>/logs/csv/) plus Weights & Biases (<run>/logs/wandb/).
# Offline by default: runs are written locally and never wait on the network; upload later with
# `wandb sync <run>/logs/wandb/offline-run-*`. An exported WANDB_MODE (e.g. disabled in tests/CI)
# wins over `mode`.
defaults:
  - wandb_schema
  - _self_
name: wandb
mode: offline           # offline | online (logger.mode=online) | disabled
project: dcomm          # wandb project
entity: null            # wandb team or user; null: the account's default
group: null             # runs of one sweep share a group; null: the sweep directory's name (single runs: none)
tags: []                # extra wandb tags
