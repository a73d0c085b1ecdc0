# @package _global_
# task=gridnav arm: discrete channel, 10 elements x 2 levels
defaults:
  - override /channel: discrete
  - _self_
channel:
  levels: 2
model:
  message_size: 10
loss:
  lam: 0
