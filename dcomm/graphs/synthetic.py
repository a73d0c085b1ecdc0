"""A seeded homophilous graph: a stochastic block model with exact edge counts and Gaussian features.

Edges are drawn uniformly among the node pairs within a class and among those across classes, as
integer indices into each pair space (no Python loop over edges, no ``nodes x nodes`` matrix), so a
million edges take seconds and little more memory than the graph itself.
"""

from __future__ import annotations

import torch
from torch import Tensor

from dcomm.graphs.config import edge_counts, pair_counts

MAX_ROUNDS = 64  # a bound on the top-up rounds of the sparse sampler (a request needs a few)


def _triangle(t: Tensor) -> tuple[Tensor, Tensor]:
    """Pair ``(i, j)``, ``i < j``, of index ``t = j (j - 1) / 2 + i`` (pairs of a set in order of ``j``)."""
    j = torch.floor((1 + torch.sqrt(1 + 8 * t.double())) / 2).long()
    j = j - (j * (j - 1) // 2 > t).long()  # float rounding: at most one off either way
    j = j + ((j + 1) * j // 2 <= t).long()
    return t - j * (j - 1) // 2, j


def _distinct(space: int, count: int, gen: torch.Generator) -> Tensor:
    """``count`` distinct integers of ``[0, space)``, a uniformly random subset, in random order."""
    if 4 * count >= space:  # dense: a permutation of the whole space costs little more than the answer
        return torch.randperm(space, generator=gen)[:count]
    have = torch.empty(0, dtype=torch.long)
    for _ in range(MAX_ROUNDS):
        missing = count - have.numel()
        if missing <= 0:
            break
        # oversample by the share of the space taken at the end (under a quarter), plus a margin
        draw = int(missing / (1 - count / space)) + 16
        have = torch.unique(torch.cat([have, torch.randint(space, (draw,), generator=gen)]))
    if have.numel() < count:
        raise ValueError(f"could not draw {count} distinct node pairs of {space} in {MAX_ROUNDS} rounds")
    return have[torch.randperm(have.numel(), generator=gen)[:count]]


def _within(members: Tensor, offsets: Tensor, sizes: Tensor, count: int, gen: torch.Generator) -> Tensor:
    """``count`` distinct pairs of nodes of one class, ``[2, count]``."""
    pairs = sizes * (sizes - 1) // 2
    ends = pairs.cumsum(0)
    t = _distinct(int(ends[-1]), count, gen)
    c = torch.searchsorted(ends, t, right=True)
    i, j = _triangle(t - (ends[c] - pairs[c]))
    return torch.stack([members[offsets[c] + i], members[offsets[c] + j]])


def _across(members: Tensor, offsets: Tensor, sizes: Tensor, count: int, gen: torch.Generator) -> Tensor:
    """``count`` distinct pairs of nodes of two classes, ``[2, count]``."""
    a, b = torch.triu_indices(sizes.numel(), sizes.numel(), 1)
    blocks = sizes[a] * sizes[b]
    ends = blocks.cumsum(0)
    t = _distinct(int(ends[-1]), count, gen)
    k = torch.searchsorted(ends, t, right=True)
    local = t - (ends[k] - blocks[k])
    i, j = local // sizes[b[k]], local % sizes[b[k]]
    return torch.stack([members[offsets[a[k]] + i], members[offsets[b[k]] + j]])


def homophilous_graph(nodes: int, classes: int, degree: float, homophily: float, features: int, signal: float,
                      seed: int = 0):
    r"""A random undirected graph whose edges mostly join nodes of one class.

    Nodes are dealt into ``classes`` as evenly as possible, in random order. Of the
    ``round(nodes * degree / 2)`` undirected edges, ``round(homophily * edges)`` join two nodes of one
    class, drawn uniformly among such pairs, and the rest two nodes of different classes, drawn
    uniformly among those pairs: no self-loops, no duplicates. Features are
    :math:`\mathbf{x}_i = s\,\boldsymbol{\mu}_{y_i} + \boldsymbol{\varepsilon}_i`, with one random unit
    vector :math:`\boldsymbol{\mu}_c` per class and standard normal noise.

    Args:
        nodes (int): number of nodes :math:`N`.
        classes (int): number of classes :math:`C`.
        degree (float): mean degree (``edge_index`` has :math:`N \cdot` ``degree`` columns, rounded).
        homophily (float): fraction of edges within a class (edge homophily).
        features (int): feature size :math:`F`.
        signal (float): :math:`s`, the length of each class mean in units of the noise.
        seed (int): seeds a generator of its own (torch's global generator is left as it was).

    Returns:
        :class:`torch_geometric.data.Data` with ``x`` :math:`[N, F]` (float), ``y`` :math:`[N]` (long)
        and ``edge_index`` :math:`[2, E]` (long, both directions of each edge, sorted by source).

    Raises:
        ValueError: when the classes have fewer node pairs than the edges asked for.
    """
    from torch_geometric.data import Data
    from torch_geometric.utils import to_undirected

    within, across = edge_counts(nodes, degree, homophily)
    have_within, have_across = pair_counts(nodes, classes)
    if within > have_within or across > have_across:
        raise ValueError(f"{within} edges within and {across} across classes asked of {nodes} nodes in {classes} "
                         f"classes, which have {have_within} and {have_across} such pairs")
    gen = torch.Generator().manual_seed(seed)
    y = torch.randperm(nodes, generator=gen) % classes
    members = torch.argsort(y, stable=True)  # the nodes of class 0, then of class 1, ...
    sizes = torch.bincount(y, minlength=classes)
    offsets = sizes.cumsum(0) - sizes
    parts = [torch.empty(2, 0, dtype=torch.long)]
    if within:
        parts.append(_within(members, offsets, sizes, within, gen))
    if across:
        parts.append(_across(members, offsets, sizes, across, gen))
    edge_index = to_undirected(torch.cat(parts, 1), num_nodes=nodes)
    means = torch.randn(classes, features, generator=gen)
    means = means / means.norm(dim=1, keepdim=True).clamp_min(1e-12)
    x = torch.randn(nodes, features, generator=gen).add_((signal * means)[y])  # one temporary [N, F]
    return Data(x=x, y=y, edge_index=edge_index)


def edge_homophily(edge_index: Tensor, y: Tensor) -> float:
    """Fraction of ``edge_index``'s columns ``[2, E]`` that join two nodes of one class (``y``: ``[N]``)."""
    if edge_index.size(1) == 0:
        return float("nan")
    return float((y[edge_index[0]] == y[edge_index[1]]).double().mean())


__all__ = ["edge_homophily", "homophilous_graph"]
