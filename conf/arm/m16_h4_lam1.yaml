# @package _global_
# discrete channel, M=16, lambda=1, message shortened to 4 features per head
defaults:
  - override /channel: discrete
  - _self_
channel:
  levels: 16
loss:
  lam: 1
  delay: 100           # as the other penalty arms: lambda = 0 first, then a linear ramp
  ramp: 100
model:
  hidden: 4
