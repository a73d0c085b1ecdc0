# @package _global_
# discrete channel, M=4, no length penalty
defaults:
  - override /channel: discrete
  - _self_
channel:
  levels: 4
loss:
  lam: 0
model:
  hidden: 8
