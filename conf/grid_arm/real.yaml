# @package _global_
# task=gridnav arm: 10 real-valued elements (32-bit floats)
defaults:
  - override /channel: real
  - _self_
model:
  message_size: 10
loss:
  lam: 0
