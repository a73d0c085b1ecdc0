# @package _global_
# discrete channel, M=8, lambda=0
defaults:
  - override /channel: discrete
  - _self_
channel:
  levels: 8
loss:
  lam: 0
model:
  hidden: 8
