# @package _global_
# task=gridnav arm: discrete channel, 2 elements x 2 levels (4 bits < log2(100) needed)
defaults:
  - override /channel: discrete
  - _self_
channel:
  levels: 2
model:
  message_size: 2
loss:
  lam: 0
