# @package _global_
# Entropy-coded wire bits on Cora: arm=wire_best (M=4, centred receiver, rate 0.15, side-coded), the
# earlier wire_best beside it (receiver offset 0), the same model without the rate term (what it sends
# of itself), against the real channel; 5 seeds each.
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
      - arm=wire_best model.receiver_offset=0
      - arm=wire_best loss.rate=0
    params:
      seed: range(5)
