# @package _global_
# Thesis Table 2: accuracy by message levels. Run: dcomm experiment=cora_levels
hydra:
  mode: MULTIRUN
  sweep:
    dir: outputs/sweeps/cora_levels
  sweeper:
    params:
      arm: real8,m16,m8,m4,m2
      seed: range(5)
