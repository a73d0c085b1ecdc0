# @package _global_
# task=gridnav arm: straight-through Gumbel-softmax, 10 elements x 16 categories
defaults:
  - override /channel: gumbel
  - _self_
channel:
  levels: 16
model:
  message_size: 10
loss:
  lam: 0
