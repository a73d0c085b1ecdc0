# @package _global_
# discrete channel, M=2, no length penalty, a wider GAT against the 1-bit channel's noise:
# 16 heads in layer 1 and 8 averaged output heads (M=2 within 3 points of real, see README)
defaults:
  - override /channel: discrete
  - _self_
channel:
  levels: 2
loss:
  lam: 0
model:
  hidden: 8
  heads: 16
  out_heads: 8
