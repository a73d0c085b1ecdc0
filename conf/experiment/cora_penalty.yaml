# @package _global_
# Thesis Table 3: accuracy and bits per edge by penalty weight lambda, M in 16 and 8 (plain sender
# with receiver_offset 0; lambda > 0 starts after 100 epochs and ramps in over 100), plus the
# real-valued baselines with 8 and 1 features per head and the discrete M=16 message shortened to
# 4 and 2 features per head (4 also with lambda 0.1, 0.3, 1). The thesis's lambda grid ends at 0.1;
# 0.3, 1 and 3 extend it, because here the penalty is a mean over elements (eq. 8).
# 31 arms x 5 seeds. Run: dcomm experiment=cora_penalty
defaults:
  - override /hydra/sweeper: dcomm
  - _self_
hydra:
  mode: MULTIRUN
  sweep:
    dir: outputs/sweeps/cora_penalty
  sweeper:
    arms:                     # each line is one or more arms: the product of its own sweeps
      - channel=discrete channel.levels=16,8 loss.lam=0
      # loss.delay: epochs at lambda = 0 first, then loss.ramp epochs of a linear ramp; model
      # selection and early stopping count only epochs at the full lambda
      - channel=discrete channel.levels=16,8 loss.lam=1e-6,1e-5,1e-4,1e-3,5e-3,1e-2,5e-2,1e-1,0.3,1,3 loss.delay=100 loss.ramp=100
      - channel=real model.hidden=8,1
      - channel=discrete channel.levels=16 model.hidden=4,2 loss.lam=0
      - channel=discrete channel.levels=16 model.hidden=4 loss.lam=1e-1,0.3,1 loss.delay=100 loss.ramp=100
    params:                   # crossed with every arm
      seed: range(5)
