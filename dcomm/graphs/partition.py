"""Graph partitions: which process owns which node (METIS through pymetis, or blocks), for execution
(:mod:`dcomm.tasks.cora.deploy`) and partition-parallel training (:mod:`dcomm.tasks.cora.partitioned`)."""

from __future__ import annotations

import torch
from torch import Tensor

PARTITIONERS = ("metis", "blocks")


def owners(nodes: int, parts: int, edge_index: Tensor | None = None, method: str = "blocks") -> Tensor:
    """The partition of each node: ``"blocks"``, ``parts`` contiguous blocks of node ids; ``"metis"``,
    METIS's partition of the (undirected) graph of ``edge_index`` into ``parts`` balanced parts with
    few cut edges (pymetis; deterministic)."""
    if method not in PARTITIONERS:
        raise ValueError(f"partitioner must be one of {', '.join(PARTITIONERS)}; got {method!r}")
    if method == "blocks" or parts == 1:
        return torch.arange(nodes) * parts // nodes
    import pymetis

    assert edge_index is not None
    neighbours: list[set[int]] = [set() for _ in range(nodes)]
    for a, b in edge_index.t().tolist():
        if a != b:
            neighbours[a].add(b)
            neighbours[b].add(a)
    _, membership = pymetis.part_graph(parts, adjacency=[sorted(n) for n in neighbours])
    return torch.tensor(list(membership), dtype=torch.long)


__all__ = ["PARTITIONERS", "owners"]
