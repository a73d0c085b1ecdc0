# @package _global_
# real-valued messages shortened to 1 feature per head
defaults:
  - override /channel: real
  - _self_
loss:
  lam: 0
model:
  hidden: 1
