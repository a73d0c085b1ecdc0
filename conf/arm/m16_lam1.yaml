# @package _global_
# discrete channel, M=16, lambda=1
defaults:
  - override /channel: discrete
  - _self_
channel:
  levels: 16
loss:
  lam: 1
model:
  hidden: 8
  norm: true
