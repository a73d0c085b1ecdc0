# @package _global_
# Entropy-coded bits per edge on Cora near the real channel's test accuracy: arm=wire_best against the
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
      - arm=wire_best
    params:
      seed: range(20)
