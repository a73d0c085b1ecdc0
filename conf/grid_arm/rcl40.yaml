# @package _global_
# task=gridnav arm: RCL, 40 Bernoulli bits trained by policy gradient (model.message_size unused)
defaults:
  - override /channel: bernoulli
  - _self_
channel:
  bits: 40
model:
  message_size: 10
loss:
  lam: 0
