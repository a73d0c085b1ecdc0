# @package _global_
# Entropy-coded wire bits on Cora: arm=wire_best (M=16), the same at M=8 and at M=8 with a lighter
# rate term, against the real channel; 5 seeds each.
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
      - arm=wire_best channel.levels=8 loss.rate=0.2
    params:
      seed: range(5)
