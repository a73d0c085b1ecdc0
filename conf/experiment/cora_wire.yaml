# @package _global_
# Entropy-coded wire bits on Cora: arm=wire_best (M=4, rate 0.15, side-coded), a variant beside it (rate
# 0.1), against the real channel; 5 seeds each.
# Run: dcomm experiment=cora_wire
defaults:
  - override /hydra/sweeper: dcomm
  - _self_
hydra:
  mode: MULTIRUN
  sweep:
    dir: outputs/sweeps/cora_wire
  sweeper:
    arms:
      - channel=real
      - arm=wire_best
      - arm=wire_best loss.rate=0.1
    params:
      seed: range(5)
