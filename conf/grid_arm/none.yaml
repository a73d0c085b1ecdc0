# @package _global_
# task=gridnav arm: no communication (receivers get zeros), the lower bound
defaults:
  - override /channel: none
  - _self_
model:
  message_size: 10
loss:
  lam: 0
