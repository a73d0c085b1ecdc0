# @package _global_
# RCL as a fair baseline: Bernoulli bits trained by policy gradient, read by the receiver as bits
# (gain 1, offset 0: not the centring and gain tuned for the dithered channel), with their own
# entropy bonus (train.msg_entropy_coeff). Works with task=gridnav and task=vmas.
# Run: dcomm task=gridnav arm=rcl_fair seed=S
defaults:
  - override /channel: bernoulli
  - _self_
model:
  receiver_gain: 1.0
  receiver_offset: 0.0
train:
  msg_entropy_coeff: 0.01
