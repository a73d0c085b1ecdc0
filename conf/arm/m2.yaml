# @package _global_
# discrete channel, M=2, no length penalty
defaults:
  - override /channel: discrete
  - _self_
channel:
  levels: 2
loss:
  lam: 0
model:
  hidden: 8
