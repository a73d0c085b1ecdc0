# @package _global_
# Thesis Table 2: accuracy by message levels, plus M=2 on a wider GAT (m2_wide). Run: dcomm experiment=cora_levels
hydra:
  mode: MULTIRUN
  sweep:
    dir: outputs/sweeps/cora_levels
  sweeper:
    params:
      arm: real8,m16,m8,m4,m2,m2_wide
      seed: range(5)
