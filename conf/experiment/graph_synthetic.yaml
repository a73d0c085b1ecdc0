# @package _global_
# Channels on three message-passing layers (GAT, GCN, GraphSAGE mean) on a synthetic graph of about 140k
# edges (10,000 nodes, mean degree 14, 10 classes, edge homophily 0.7, class signal 0.5 in 128 features) with
# random splits of 5,000 test nodes (each seed its own split): the real channel, the discrete channel at M=16
# and 4, M=16 with the length penalty, and M=4 trained against the dithered prior's rate; 15 arms x 10 seeds.
# Run: dcomm experiment=graph_synthetic launcher=joblib train.threads=1
defaults:
  - override /hydra/sweeper: dcomm
  - _self_
task:
  dataset: synthetic
  synthetic:
    nodes: 10000
    degree: 14
    classes: 10
    homophily: 0.7
    signal: 0.5
  split:
    kind: random
    test: 5000
    val: 1000
hydra:
  mode: MULTIRUN
  sweep:
    dir: outputs/sweeps/graph_synthetic
  sweeper:
    arms:                     # each line is one or more arms: the product of its own sweeps
      - model=gat,gcn,sage channel=real
      - model=gat,gcn,sage channel=discrete channel.levels=16,4
      - model=gat,gcn,sage channel=discrete channel.levels=16 loss.lam=0.1 loss.delay=100 loss.ramp=100
      - model=gat,gcn,sage channel=discrete channel.levels=4 model.prior=dithered loss.rate=0.15 loss.delay=100 loss.ramp=100
    params:                   # crossed with every arm
      seed: range(10)
