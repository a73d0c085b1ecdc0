# loss = task loss + lam * mean over edges, steps and elements of log2(M z + 1)
#        + rate * mean expected entropy-coded bits per element under the learned prior.
defaults:
  - length_schema
  - _self_
name: length
lam: 0.0                # lambda >= 0; 0 trains without a length penalty
rate: 0.0               # >= 0; the rate term's weight (0: the prior is still fitted, the sender pays nothing)
# Schedule of both weights, in the task's unit (Cora: epochs; gridnav: env steps): the weight is 0 for the first
# `delay`, then rises linearly to lam over `ramp` (0: at once). A delay lets the task learn to
# communicate before the penalty starts pruning messages (on the grid, lam = 0.01 from the start
# silenced the messages within 200k steps and the team never learned).
delay: 0
ramp: 0
