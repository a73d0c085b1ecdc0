"""Neighbour sampling for PyG's :class:`~torch_geometric.loader.NeighborLoader` in plain torch.

PyG's own :class:`~torch_geometric.sampler.NeighborSampler` samples through ``pyg-lib`` or
``torch-sparse``, compiled packages with no wheel for every torch; :class:`TorchNeighborSampler` is
that sampler with its homogeneous ``_sample`` written in torch, drawing from a
:class:`torch.Generator` of its own (never torch's global one), so the batches of a seed are the same
on every machine, whichever of those packages is installed. :func:`neighbor_loader` builds the
``NeighborLoader`` over a set of seed nodes with it.

What it samples is what PyG's samplers sample (``subgraph_type="directional"``, without
replacement): starting from the seed nodes, each node reached at hop ``h`` draws up to
``fanout[h]`` of its in-neighbours uniformly (``-1``: all of them), nodes are numbered in the order
they are first reached (the seeds first), and the subgraph holds exactly the sampled edges,
``edge_index[0]`` the sender (neighbour), ``edge_index[1]`` the receiver.
"""

from __future__ import annotations

import warnings
from typing import Any, Optional, Sequence

import torch
from torch import Tensor
from torch_geometric.data import Data
from torch_geometric.loader import NeighborLoader
from torch_geometric.sampler import NeighborSampler, SamplerOutput

ALL = -1  # a fanout entry that takes every neighbour


class TorchNeighborSampler(NeighborSampler):
    """:class:`~torch_geometric.sampler.NeighborSampler` of a homogeneous graph, sampling in torch.

    Args:
        data: the graph (``edge_index`` ``(2, E)``, ``num_nodes`` ``N``).
        fanout: in-neighbours drawn per node at each hop from the seeds (``-1``: all); hop 0 is the
            seeds' own neighbours (a GNN's last layer).
        generator: the draws' random source (its state is the sampler's whole state).

    Seeds are expected distinct (a loader's batch of input nodes is).
    """

    def __init__(self, data: Data, fanout: Sequence[int], generator: torch.Generator) -> None:
        with warnings.catch_warnings():  # PyG warns that sampling without pyg-lib is deprecated: not ours
            warnings.filterwarnings("ignore", message=".*pyg-lib.*")
            super().__init__(data, num_neighbors=list(fanout))
        # a stable sort, so each node's neighbour order does not depend on which sort PyG has
        row, col = data.edge_index
        self.perm = torch.sort(col, stable=True).indices
        self.row = row[self.perm]
        self.colptr = torch.zeros(self.num_nodes + 1, dtype=torch.long)
        self.colptr[1:] = torch.bincount(col, minlength=self.num_nodes).cumsum(0)
        self.generator = generator

    def _sample(self, seed: Any, seed_time: Optional[Tensor] = None, **kwargs: Any) -> SamplerOutput:
        """The subgraph reached from ``seed`` ``(S,)`` (global node ids): ``node`` ``(n,)`` (seeds
        first), ``row``/``col`` ``(m,)`` (local sender/receiver), ``edge`` ``(m,)`` (positions in the
        CSC order, mapped to edge ids by :attr:`perm`)."""
        if isinstance(seed, dict) or seed_time is not None or self.disjoint:
            raise NotImplementedError("TorchNeighborSampler samples homogeneous graphs without time or disjoint "
                                      "subgraphs")
        local = torch.full((self.num_nodes,), -1, dtype=torch.long)
        local[seed] = torch.arange(seed.numel())
        nodes, rows, cols, edges = [seed], [], [], []
        frontier, count = seed, seed.numel()
        for fanout in self.num_neighbors.get_mapped_values():
            pos, target = self._draw(frontier, int(fanout))
            src = self.row[pos]
            new = src[local[src] < 0]
            uniq, inverse = torch.unique(new, return_inverse=True)
            first = torch.full((uniq.numel(),), new.numel(), dtype=torch.long)
            first.scatter_reduce_(0, inverse, torch.arange(new.numel()), "amin")
            fresh = uniq[torch.argsort(first)]  # the new nodes, in the order they were first reached
            local[fresh] = torch.arange(count, count + fresh.numel())
            count += fresh.numel()
            rows.append(local[src])
            cols.append(local[frontier][target])
            edges.append(pos)
            nodes.append(fresh)
            frontier = fresh
        return SamplerOutput(node=torch.cat(nodes), row=torch.cat(rows), col=torch.cat(cols), edge=torch.cat(edges),
                             batch=None, num_sampled_nodes=[n.numel() for n in nodes],
                             num_sampled_edges=[e.numel() for e in edges])

    def _draw(self, frontier: Tensor, fanout: int) -> tuple[Tensor, Tensor]:
        """Up to ``fanout`` in-edges of each frontier node, without replacement: their CSC positions and
        the index of their receiver in ``frontier``, both ``(m,)``, in CSC order."""
        start = self.colptr[frontier]
        degree = self.colptr[frontier + 1] - start
        target = torch.repeat_interleave(torch.arange(frontier.numel()), degree)
        offset = torch.cumsum(degree, 0) - degree
        pos = start[target] + torch.arange(target.numel()) - offset[target]
        if fanout == ALL or not bool((degree > fanout).any()):
            return pos, target
        # a uniform subset per node: each candidate's rank among its node's candidates in a random order
        order = torch.argsort(torch.rand(target.numel(), generator=self.generator))
        order = order[torch.sort(target[order], stable=True).indices]  # by node, randomly within a node
        keep = torch.empty(target.numel(), dtype=torch.bool)
        keep[order] = torch.arange(target.numel()) - offset[target[order]] < fanout
        return pos[keep], target[keep]


def neighbor_loader(data: Data, seeds: Tensor, batch_size: int, fanout: Sequence[int], generator: torch.Generator,
                    shuffle: bool = True) -> NeighborLoader:
    """PyG's ``NeighborLoader`` over ``seeds`` (a bool mask ``(N,)`` or node ids), batches of
    ``batch_size`` seeds in an order drawn from ``generator`` (``shuffle``), neighbours drawn by
    :class:`TorchNeighborSampler` from the same generator.

    Each batch is a :class:`~torch_geometric.data.Data` of the sampled subgraph: node attributes
    (``x``, ``y``, masks) of its ``n`` nodes, ``edge_index`` ``(2, m)``, ``n_id`` ``(n,)`` and
    ``e_id`` ``(m,)`` (global ids), and ``batch_size``: its first ``batch_size`` nodes are the seeds.
    """
    if seeds.dtype == torch.bool:
        seeds = seeds.nonzero().view(-1)
    sampler = TorchNeighborSampler(data, fanout, generator)
    return NeighborLoader(data, num_neighbors=list(fanout), input_nodes=seeds, batch_size=batch_size,
                          shuffle=shuffle, generator=generator, neighbor_sampler=sampler)


__all__ = ["ALL", "TorchNeighborSampler", "neighbor_loader"]
