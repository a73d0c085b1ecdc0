# @package _global_
# arm=wire_best distilled from the real channel's GAT of the same seed (teacher=real at temperature 4), the
# rate term at a higher weight to pay for the more informative messages the teacher teaches
# (docs/design.md, "Distillation"; screened on seeds 10-12 in experiment=cora_screen).
# Run: dcomm arm=wire_distill seed=S      (experiment=cora_wire runs it over seeds 0-19 beside real)
defaults:
  - wire_best
  - override /teacher: real
  - _self_
teacher:
  weight: 1.0
  temperature: 4.0
loss:
  rate: 0.35
