# @package _global_
# discrete channel, M=8, lambda=1e-4
defaults:
  - override /channel: discrete
  - _self_
channel:
  levels: 8
loss:
  lam: 1e-4
model:
  hidden: 8
  norm: true
  sender_gain: 3.0     # with norm, z = sigmoid(3 * standardized x + 20 b)
