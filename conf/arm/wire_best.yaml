# @package _global_
# Few entropy-coded bits per edge near the real channel's test accuracy without a teacher
# (docs/results/cora_wire; distilled from the real channel's GAT it is arm=wire_distill, the page's fewest
# bits within a point of real): discrete M=4, 4 features per head, a centred receiver (offset 0.5:
# the GAT learns from the first epochs, where offset 0 stays near chance for dozens), the rate term at
# 0.15 after 100 epochs, ramped in over 100, trained against the dither-conditioned prior and coded
# under the side prior (each link given its receiver's own z: docs/design.md).
# Run: dcomm task=cora arm=wire_best seed=S      (experiment=cora_wire sweeps it over seeds 0-19)
defaults:
  - override /channel: discrete
  - _self_
channel:
  levels: 4
model:
  hidden: 4
  receiver_offset: 0.5
  prior: side
  rate_prior: dithered
loss:
  rate: 0.15
  delay: 100
  ramp: 100
