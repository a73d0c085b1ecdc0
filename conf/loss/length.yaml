# loss = task loss + lam * mean over edges, steps and elements of log2(M z + 1).
defaults:
  - length_schema
  - _self_
name: length
lam: 0.0                # lambda >= 0; 0 trains without a length penalty
