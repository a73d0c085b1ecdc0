# @package _global_
# The grid's messages on the wire: arm=grid_wire (the sender reads only the other robot's goal, no
# dither, so each message is sent once per episode); 5 seeds. Run: dcomm experiment=grid_wire
defaults:
  - override /hydra/sweeper: dcomm
  - _self_
hydra:
  mode: MULTIRUN
  sweep:
    dir: outputs/sweeps/grid_wire
  sweeper:
    arms:
      - arm=grid_wire
    params:
      seed: range(5)
