"""dcomm/graphs/synthetic.py: the seeded homophilous graph is simple, undirected, seeded, and has the
degree, homophily and feature signal it was asked for."""

from __future__ import annotations

import pytest
import torch
from torch_geometric.utils import coalesce, contains_self_loops, is_undirected

from dcomm.graphs.config import pair_counts
from dcomm.graphs.synthetic import _triangle, edge_homophily, homophilous_graph

SIZES = [  # nodes, classes, degree, homophily
    (500, 4, 6.0, 0.8),
    (2000, 7, 3.9, 0.3),
    (300, 2, 20.0, 0.0),
    (300, 3, 12.0, 1.0),
    (20, 2, 9.0, 0.5),  # dense: more than a quarter of the pairs of each kind
]


@pytest.mark.parametrize("nodes, classes, degree, homophily", SIZES)
def test_the_graph_is_simple_undirected_and_as_asked(nodes, classes, degree, homophily):
    g = homophilous_graph(nodes, classes, degree, homophily, features=8, signal=1.0, seed=3)
    ei = g.edge_index
    assert g.x.shape == (nodes, 8) and g.x.dtype == torch.float32
    assert g.y.shape == (nodes,) and g.y.dtype == torch.long and ei.dtype == torch.long
    assert not contains_self_loops(ei) and is_undirected(ei, num_nodes=nodes)
    assert coalesce(ei, num_nodes=nodes).size(1) == ei.size(1)  # no duplicates
    assert int(ei.min()) >= 0 and int(ei.max()) < nodes
    assert ei.size(1) / nodes == pytest.approx(degree, abs=2 / nodes)  # rounded to whole edges
    assert edge_homophily(ei, g.y) == pytest.approx(homophily, abs=1 / ei.size(1))
    sizes = torch.bincount(g.y, minlength=classes)
    assert int(sizes.max() - sizes.min()) <= 1  # classes dealt evenly


def test_the_same_seed_gives_the_same_graph_and_leaves_the_global_generator_alone():
    state = torch.random.get_rng_state()
    a, b, c = (homophilous_graph(400, 3, 5.0, 0.7, 16, 1.0, seed=s) for s in (1, 1, 2))
    assert torch.equal(torch.random.get_rng_state(), state)
    for key in ("x", "y", "edge_index"):
        assert torch.equal(a[key], b[key]), key
    assert not torch.equal(a.y, c.y) and a.edge_index.shape == c.edge_index.shape
    assert not torch.equal(a.edge_index, c.edge_index)


def test_a_complete_graph_takes_every_pair():
    nodes, classes = 10, 2
    within, across = pair_counts(nodes, classes)
    g = homophilous_graph(nodes, classes, nodes - 1.0, within / (within + across), 4, 0.0, seed=0)
    assert g.edge_index.size(1) == nodes * (nodes - 1)


def test_too_many_edges_for_the_pairs_is_refused():
    with pytest.raises(ValueError, match="within and .* across classes asked of 10 nodes"):
        homophilous_graph(10, 5, 8.0, 1.0, 4, 1.0)


def _nearest_mean_accuracy(g) -> float:
    """Nearest class mean, fitted on half of the nodes, scored on the other half."""
    half = g.num_nodes // 2
    fit = torch.zeros(int(g.y.max()) + 1, g.x.size(1)).index_add_(0, g.y[:half], g.x[:half])
    fit /= torch.bincount(g.y[:half]).unsqueeze(1)
    pred = torch.cdist(g.x[half:], fit).argmin(1)
    return float((pred == g.y[half:]).float().mean())


def test_the_signal_sets_how_well_features_alone_separate_the_classes():
    accuracy = [_nearest_mean_accuracy(homophilous_graph(4000, 4, 2.0, 0.5, 32, s, seed=0)) for s in (0.0, 1.0, 4.0)]
    assert accuracy[0] < 0.3 < accuracy[1] < accuracy[2] and accuracy[2] > 0.95


def test_pair_indices_map_back_to_each_pair_once():
    t = torch.arange(45)
    i, j = _triangle(t)
    assert torch.all(i < j) and torch.all(j < 10)
    assert len({(a, b) for a, b in zip(i.tolist(), j.tolist())}) == 45
    big = torch.tensor([10**10 + k for k in range(-3, 4)] + [2**40])  # float64 square roots, corrected
    i, j = _triangle(big)
    assert torch.equal(j * (j - 1) // 2 + i, big) and torch.all((0 <= i) & (i < j))
