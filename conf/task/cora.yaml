# Node classification on a graph: a Planetoid citation graph with its standard public split
# (140/500/1000 on Cora) by default, else a synthetic graph or a graph of your own (task.loader).
defaults:
  - cora_schema
  - _self_
name: cora
dataset: Cora           # Cora | CiteSeer | PubMed (Planetoid) | synthetic (the task.synthetic graph below)
loader: null            # a graph of your own: "package.module:function", a function of no arguments that
                        # returns a torch_geometric.data.Data with x, y, edge_index (and, for
                        # split.kind=standard, train_mask/val_mask/test_mask); its folder on PYTHONPATH
synthetic:              # task.dataset=synthetic: a seeded homophilous graph (dcomm/graphs/synthetic.py)
  nodes: 1000
  classes: 4            # nodes are dealt into classes evenly
  degree: 8.0           # mean number of neighbours
  homophily: 0.8        # fraction of edges within a class (1/classes: no more than chance)
  features: 128
  signal: 1.0           # length of each class's feature mean in noise units; 0: features carry no class
  seed: 0               # draws the graph (the same graph for every run seed)
split:
  kind: standard        # standard: the graph's own masks | random: drawn as below
  train_per_class: 20   # random: training nodes of each class; null: every node outside val and test
  val: 0.1              # random: a share of all nodes (float) or a count (int)
  test: 0.2             # random: a share of all nodes (float) or a count (int)
  seed: null            # random: seeds the split; null: the run's seed (each run seed draws its own)
