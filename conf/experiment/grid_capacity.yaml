# @package _global_
# Thesis Figure 4 on the grid task: message capacity. 10 elements with real values and with 16, 8,
# 4, 2 levels; 5 and 2 elements with 2 levels. 7 arms x 3 seeds. Run: dcomm experiment=grid_capacity
defaults:
  - override /task: gridnav
  - override /hydra/sweeper: dcomm
  - _self_
model:
  message_size: 10            # message elements, unless an arm sets its own
hydra:
  mode: MULTIRUN
  sweep:
    dir: outputs/sweeps/grid_capacity
  sweeper:
    arms:                     # each line is one or more arms: the product of its own sweeps
      - channel=real
      - channel=discrete channel.levels=16,8,4,2
      - channel=discrete channel.levels=2 model.message_size=5,2
    params:                   # crossed with every arm
      seed: range(3)
