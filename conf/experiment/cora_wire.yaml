# @package _global_
# Entropy-coded bits per edge on Cora near the real channel's test accuracy: arm=wire_best, and
# arm=wire_distill (wire_best distilled from the real channel's GAT, at rates 0.35 and 0.25), against the
# real channel, 20 seeds each (the confirmation the 5-seed intervals could not give).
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
      - arm=wire_distill
      - arm=wire_best
      - arm=wire_distill loss.rate=0.25
    params:
      seed: range(20)
