# @package _global_
# Few entropy-coded wire bits per edge at a test accuracy near the real channel's, from a single-seed
# search (5 seeds: docs/results/cora_wire): discrete M=16, 4 features per head, the dither-conditioned
# prior, and the rate term at 0.3 after 100 epochs, ramped in over 100.
# Run: dcomm task=cora arm=wire_best seed=S      (experiment=cora_wire sweeps it over 5 seeds)
defaults:
  - override /channel: discrete
  - _self_
channel:
  levels: 16
model:
  hidden: 4
  prior: dithered
loss:
  rate: 0.3
  delay: 100
  ramp: 100
