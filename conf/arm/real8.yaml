# @package _global_
# real-valued messages, 8 features per head (the GAT default)
defaults:
  - override /channel: real
  - _self_
loss:
  lam: 0
model:
  hidden: 8
