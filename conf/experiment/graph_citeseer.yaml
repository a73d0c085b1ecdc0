# @package _global_
# Channels on three message-passing layers (GAT, GCN, GraphSAGE mean) on CiteSeer with random splits of
# 1,500 test nodes (each seed its own split): the real channel, the discrete channel at M=16 and 4, M=16
# with the length penalty, and M=4 trained against the dithered prior's rate; 15 arms x 10 seeds.
# Run: dcomm experiment=graph_citeseer launcher=joblib train.threads=1
defaults:
  - override /hydra/sweeper: dcomm
  - _self_
task:
  dataset: CiteSeer
  split:
    kind: random
    test: 1500
    val: 500
hydra:
  mode: MULTIRUN
  sweep:
    dir: outputs/sweeps/graph_citeseer
  sweeper:
    arms:                     # each line is one or more arms: the product of its own sweeps
      - model=gat,gcn,sage channel=real
      - model=gat,gcn,sage channel=discrete channel.levels=16,4
      - model=gat,gcn,sage channel=discrete channel.levels=16 loss.lam=0.1 loss.delay=100 loss.ramp=100
      - model=gat,gcn,sage channel=discrete channel.levels=4 model.prior=dithered loss.rate=0.15 loss.delay=100 loss.ramp=100
    params:                   # crossed with every arm
      seed: range(10)
