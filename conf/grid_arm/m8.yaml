# @package _global_
# task=gridnav arm: discrete channel, 10 elements x 8 levels
defaults:
  - override /channel: discrete
  - _self_
channel:
  levels: 8
model:
  message_size: 10
loss:
  lam: 0
