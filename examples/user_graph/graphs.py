"""A small graph built here, as a researcher's own loader would return it: ``load()`` -> ``Data``.

Communities on rings: each class is a ring of nodes, each node linked to its nearest ring neighbours
(a within-class lattice) and, now and then, to a random node of another class. Features are a noisy
indicator of the class. The graph carries its own split (``train_mask``, ``val_mask``, ``test_mask``),
which ``task.split.kind=standard`` keeps.
"""

from __future__ import annotations

import torch
from torch_geometric.data import Data

CLASSES, PER_CLASS, FEATURES = 4, 60, 16
RING = 2          # ring neighbours on each side within a class
ACROSS = 0.1      # links to other classes, per node
SEED = 0


def load() -> Data:
    """The graph: ``x`` [240, 16], ``y`` [240], ``edge_index`` [2, E] (both directions) and its masks:
    10 training nodes per class, 60 validation and 100 test nodes."""
    gen = torch.Generator().manual_seed(SEED)
    nodes = CLASSES * PER_CLASS
    y = torch.arange(nodes) // PER_CLASS
    pos = torch.arange(nodes) % PER_CLASS
    src = torch.arange(nodes).repeat(RING)
    step = torch.arange(1, RING + 1).repeat_interleave(nodes)
    dst = y[src] * PER_CLASS + (pos[src] + step) % PER_CLASS  # the next RING nodes on the class's ring
    links = int(ACROSS * nodes)
    a = torch.randint(nodes, (links,), generator=gen)
    b = (a + PER_CLASS * torch.randint(1, CLASSES, (links,), generator=gen)) % nodes  # another class
    src, dst = torch.cat([src, a]), torch.cat([dst, b])
    edge_index = torch.unique(torch.stack([torch.cat([src, dst]), torch.cat([dst, src])]), dim=1)
    x = torch.randn(nodes, FEATURES, generator=gen)
    x[torch.arange(nodes), y] += 1.5
    order = torch.randperm(nodes, generator=gen)
    train = torch.zeros(nodes, dtype=torch.bool)
    for c in range(CLASSES):
        train[order[y[order] == c][:10]] = True
    rest = order[~train[order]]
    val, test = torch.zeros(nodes, dtype=torch.bool), torch.zeros(nodes, dtype=torch.bool)
    val[rest[:60]], test[rest[60:160]] = True, True
    return Data(x=x, y=y, edge_index=edge_index, train_mask=train, val_mask=val, test_mask=test)
