# Node classification on a Planetoid citation graph, standard public split (140/500/1000 on Cora).
defaults:
  - cora_schema
  - _self_
name: cora
dataset: Cora           # Cora | CiteSeer | PubMed
