# @package _global_
# Entropy-coded wire bits on Cora: arm=wire_best (M=8, rate 0.2) and the candidates beside it (M=16
# and M=8 at rate 0.3), against the real channel; 5 seeds each.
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
      - arm=wire_best channel.levels=16,8 loss.rate=0.3
      - arm=wire_best
    params:
      seed: range(5)
