# Full-batch Adam, model selection by validation accuracy.
defaults:
  - cora_schema
  - _self_
name: cora
epochs: 200             # full-batch training epochs
lr: 0.005               # Adam learning rate
weight_decay: 5.0e-4    # L2 on all parameters
log_every: 50           # progress line every N epochs (0: quiet)
threads: 0              # torch CPU threads (0: torch's default)
