# @package _global_
# Thesis Figure 4 on the grid task: message capacity. 10 elements with real values and 16, 8, 4,
# 2 levels; 5 and 2 elements with 2 levels. Run: dcomm experiment=grid_capacity
defaults:
  - override /task: gridnav
hydra:
  mode: MULTIRUN
  sweep:
    dir: outputs/sweeps/grid_capacity
  sweeper:
    params:
      grid_arm: real,m16,m8,m4,m2,m2_n5,m2_n2
      seed: range(3)
