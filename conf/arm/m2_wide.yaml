# @package _global_
# Discrete channel with M=2 on a wider GAT against the 1-bit channel's noise: 16 heads in layer 1
# and 8 averaged output heads (the GAT default is 8 and 1). Cora only (model: gat).
# Run: dcomm arm=m2_wide      (experiment=cora_levels sweeps it as one of its arms)
defaults:
  - override /channel: discrete
  - _self_
channel:
  levels: 2
model:
  heads: 16
  out_heads: 8
