# @package _global_
# Thesis Table 2: accuracy by message levels M. Real-valued messages (8 features per head), the
# discrete channel with M in 16, 8, 4, 2, and M=2 on a wider GAT (arm=m2_wide); 6 arms x 5 seeds.
# Run: dcomm experiment=cora_levels
defaults:
  - override /hydra/sweeper: dcomm
  - _self_
hydra:
  mode: MULTIRUN
  sweep:
    dir: outputs/sweeps/cora_levels
  sweeper:
    arms:                     # each line is one or more arms: the product of its own sweeps
      - channel=real
      - channel=discrete channel.levels=16,8,4,2
      - arm=m2_wide
    params:                   # crossed with every arm
      seed: range(5)
