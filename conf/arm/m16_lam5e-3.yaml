# @package _global_
# discrete channel, M=16, lambda=5e-3
defaults:
  - override /channel: discrete
  - _self_
channel:
  levels: 16
loss:
  lam: 5e-3
model:
  hidden: 8
  norm: true
  sender_gain: 3.0     # with norm, z = sigmoid(3 * standardized x + 20 b)
