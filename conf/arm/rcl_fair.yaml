# @package _global_
# RCL as a fair baseline: Bernoulli bits trained by policy gradient, read by the receiver as centred bits,
# +-1 (gain 2, offset 0.5: not the gain of 4 tuned for the dithered channel), with the message bits' own
# entropy bonus available (train.msg_entropy_coeff, off here). Works with task=gridnav and task=vmas.
# Which reading and bonus, and why: docs/design.md ("A fair RCL") and docs/results/grid_rcl_*.
# Run: dcomm task=gridnav arm=rcl_fair seed=S
defaults:
  - override /channel: bernoulli
  - _self_
model:
  receiver_gain: 2.0
  receiver_offset: 0.5
train:
  msg_entropy_coeff: 0.0
