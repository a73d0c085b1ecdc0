# @package _global_
# discrete channel, M=16, no length penalty, message shortened to 2 features per head
defaults:
  - override /channel: discrete
  - _self_
channel:
  levels: 16
loss:
  lam: 0
model:
  hidden: 2
