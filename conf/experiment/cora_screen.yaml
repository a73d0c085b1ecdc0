# @package _global_
# Screening candidates for entropy-coded bits per edge near the real channel (seeds 10-12, kept apart from
# the 0-19 of the confirmation in experiment=cora_wire): arm=wire_best with distillation from the real
# channel's GAT of the same seed (teacher=real), at several weights, temperatures and rates, and with fewer
# features per head; wire_best beside them (the real channel's runs of these seeds are the teachers).
# Run: dcomm experiment=cora_screen
defaults:
  - override /hydra/sweeper: dcomm
  - _self_
hydra:
  mode: MULTIRUN
  sweep:
    dir: outputs/sweeps/cora_screen
  sweeper:
    arms:
      - arm=wire_best teacher=real teacher.weight=1,0.3 teacher.temperature=2
      - arm=wire_best teacher=real teacher.weight=1 teacher.temperature=4
      - arm=wire_best teacher=real teacher.weight=1 teacher.temperature=2,4 loss.rate=0.25
      - arm=wire_best
      - arm=wire_best teacher=real teacher.weight=1 teacher.temperature=4 loss.rate=0.5
      - arm=wire_best teacher=real teacher.weight=1 teacher.temperature=4 loss.rate=0.25 model.hidden=3
    params:
      seed: range(10,13)
