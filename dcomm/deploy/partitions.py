"""Graph partitions for execution: :func:`dcomm.graphs.partition.owners` (the graphs layer holds it, so that
partition-parallel training uses the same partitions)."""

from __future__ import annotations

from dcomm.graphs.partition import PARTITIONERS, owners

__all__ = ["PARTITIONERS", "owners"]
