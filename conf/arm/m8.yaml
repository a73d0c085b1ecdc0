# @package _global_
# discrete channel, M=8, no length penalty
defaults:
  - override /channel: discrete
  - _self_
channel:
  levels: 8
loss:
  lam: 0
model:
  hidden: 8
