# @package _global_
# Thesis Figure 3 on the grid task: channel types at 40 bits per message (real-valued as the upper
# bound, no messages as the lower bound); 5 arms x 3 seeds. Run: dcomm experiment=grid_channels
defaults:
  - override /task: gridnav
  - override /hydra/sweeper: dcomm
  - _self_
model:
  message_size: 10            # message elements (the bernoulli channel sends channel.bits instead)
hydra:
  mode: MULTIRUN
  sweep:
    dir: outputs/sweeps/grid_channels
  sweeper:
    arms:                     # each line is one arm here
      - channel=real                          # 10 32-bit floats
      - channel=discrete channel.levels=16    # 10 elements x 16 levels (40 bits at fixed length)
      - channel=bernoulli channel.bits=40     # RCL: 40 Bernoulli bits trained by policy gradient
      - channel=gumbel channel.levels=16      # straight-through Gumbel-softmax, 10 x 16 categories
      - channel=none                          # no communication (receivers get zeros)
    params:                   # crossed with every arm
      seed: range(3)
