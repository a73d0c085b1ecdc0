# @package _global_
# discrete channel, M=16, lambda=1e-3
defaults:
  - override /channel: discrete
  - _self_
channel:
  levels: 16
loss:
  lam: 1e-3
model:
  hidden: 8
  norm: true
