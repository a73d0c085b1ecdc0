# @package _global_
# task=gridnav arm: discrete channel, 5 elements x 2 levels
defaults:
  - override /channel: discrete
  - _self_
channel:
  levels: 2
model:
  message_size: 5
loss:
  lam: 0
