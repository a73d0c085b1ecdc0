# loss = task loss + lam * mean over edges, steps and elements of log2(M z + 1).
defaults:
  - length_schema
  - _self_
name: length
lam: 0.0                # lambda >= 0; 0 trains without a length penalty
# Schedule, in the task's unit (Cora: epochs; gridnav: env steps): the weight is 0 for the first
# `delay`, then rises linearly to lam over `ramp` (0: at once). A delay lets the task learn to
# communicate before the penalty starts pruning messages (on the grid, lam = 0.01 from the start
# silenced the messages within 200k steps and the team never learned).
delay: 0
ramp: 0
