# @package _global_
# Thesis Figure 3 on the grid task: channel types at 40 bits per message (real-valued as the
# upper bound, no messages as the lower bound), 3 seeds. Run: dcomm experiment=grid_channels
defaults:
  - override /task: gridnav
hydra:
  mode: MULTIRUN
  sweep:
    dir: outputs/sweeps/grid_channels
  sweeper:
    params:
      grid_arm: real,m16,rcl40,gumbel16,none
      seed: range(3)
