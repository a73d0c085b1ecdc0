# @package _global_
# Entropy-coded wire bits on Cora: arm=wire_best (M=16) and the same at M=8 against the real
# channel, 5 seeds each.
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
      - arm=wire_best channel.levels=16,8
    params:
      seed: range(5)
