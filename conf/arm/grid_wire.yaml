# @package _global_
# The grid's cheapest messages on the wire: the sender reads only the other robot's goal
# (model.message_from=goal) and the discrete channel rounds without dither (channel.dither=none),
# so a message is a function of the goal alone and stays the same for the whole episode; sent on
# change, it costs about one goal's worth of bits per episode (eval_on_change_bits_per_episode).
# Run: dcomm arm=grid_wire seed=S      (10x10 grid, 2M env steps)
defaults:
  - override /task: gridnav
  - override /channel: discrete
  - _self_
channel:
  levels: 16
  dither: none
model:
  message_from: goal
