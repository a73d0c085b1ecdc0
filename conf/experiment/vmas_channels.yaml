# @package _global_
# Channel types on the VMAS tasks: real-valued messages as the upper bound, discrete M=16, RCL with its
# bits read as centred +-1 (arm=rcl_fair), Gumbel, no messages as the lower bound, and the env's own
# discrete communication (10 symbols a step) as a reference, on both scenarios; 3 seeds. Run: dcomm experiment=vmas_channels
defaults:
  - override /task: vmas
  - override /hydra/sweeper: dcomm
  - _self_
model:
  message_size: 10            # message elements (the bernoulli channel sends channel.bits instead)
hydra:
  mode: MULTIRUN
  sweep:
    dir: outputs/sweeps/vmas_channels
  sweeper:
    arms:                     # each line is one arm here
      - channel=real                          # 10 32-bit floats
      - channel=discrete channel.levels=16    # 10 elements x 16 levels
      - arm=rcl_fair channel.bits=40          # RCL: 40 Bernoulli bits, read as centred +-1 bits
      - channel=gumbel channel.levels=16      # straight-through Gumbel-softmax, 10 x 16 categories
      - channel=none                          # no communication (receivers get zeros)
      - channel=none env.comm=10              # the env's own communication: one of 10 symbols per step
    params:                   # crossed with every arm
      env.scenario: simple_reference,simple_speaker_listener
      seed: range(3)
