# @package _global_
# task=gridnav arm: discrete channel, 10 elements x 16 levels (40 bits at fixed length)
defaults:
  - override /channel: discrete
  - _self_
channel:
  levels: 16
model:
  message_size: 10
loss:
  lam: 0
