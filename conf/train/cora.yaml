# Full-batch Adam as in the GAT paper: early stopping with patience, model selection by val accuracy.
defaults:
  - cora_schema
  - _self_
name: cora
epochs: 1000            # most full-batch training epochs
patience: 100           # stop when neither val accuracy nor val loss improved for this many epochs (0: never)
lr: 0.005               # Adam learning rate
weight_decay: 5.0e-4    # L2 on all parameters
log_every: 50           # progress line every N epochs (0: quiet)
threads: 0              # torch CPU threads (0: torch's default)
checkpoint_every: 50    # save checkpoint.pt (model, optimizer, RNG, early stopping) every N epochs (0: never);
                        # `resume=true` (single run) or relaunching a sweep continues from it
