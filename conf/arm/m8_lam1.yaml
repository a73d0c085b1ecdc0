# @package _global_
# discrete channel, M=8, lambda=1
defaults:
  - override /channel: discrete
  - _self_
channel:
  levels: 8
loss:
  lam: 1
  delay: 100           # epochs at lambda = 0 first, then a linear ramp; model selection and early
  ramp: 100            # stopping count only epochs at the full lambda (from the start, lambda >= 0.3 collapses)
model:
  hidden: 8
