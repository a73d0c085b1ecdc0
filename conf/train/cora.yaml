# Adam as in the GAT paper (full-batch by default, or on sampled mini-batches: train.batch), early stopping
# with patience, model selection by val accuracy (always on the full graph).
defaults:
  - cora_schema
  - _self_
name: cora
epochs: 1000            # most training epochs (full-batch: a step; train.batch: a pass over the training nodes)
patience: 100           # stop when neither val accuracy nor val loss improved for this many epochs (0: never)
lr: 0.005               # Adam learning rate
weight_decay: 5.0e-4    # L2 on all parameters
log_every: 50           # progress line every N epochs (0: quiet)
threads: 0              # torch CPU threads (0: torch's default)
checkpoint_every: 50    # save checkpoint.pt (model, optimizer, RNG, early stopping) every N epochs (0: never);
                        # `resume=true` (single run) or relaunching a sweep continues from it
batch: null             # null: full-batch; N: mini-batches of N training nodes (the loss is on them), each on
                        # the subgraph PyG's NeighborLoader samples around them (dcomm/tasks/cora/minibatch.py)
fanout: [10, 10]        # train.batch: neighbours sampled per node, first of each batch node, then of each of
                        # those (-1: all); one entry per layer of the two-layer model
batch_seed: null        # train.batch: seeds the batches' order and neighbour draws; null: the run's seed
partitions: null        # null: train in this process; P: partition-parallel over P ranks on this machine (gloo on
                        # 127.0.0.1; this process is rank 0 and keeps the run's files), cut links' messages
                        # cross as the channel's streams (dcomm/tasks/cora/partitioned.py, docs/distributed.md)
partitioner: metis      # train.partitions: metis (pymetis, few cut edges) | blocks (contiguous node ids)
wire: coded             # train.partitions: what crosses a cut link: coded (the channel's entropy-coded stream
                        # under the prior, else its framed stream) | fixed (a byte or more per symbol; float32)
link_mbit: null         # train.partitions: null: loopback as it is; R: each rank's sends held to R Mbit/s (a token
                        # bucket: the cut links' messages and gradients, not the gradients' all-reduce)
