"""Graphs for node classification: Planetoid datasets, a seeded synthetic homophilous graph, a user's
own graph by import path, and their splits; :func:`build_graph` makes one from a task's config, and
:func:`neighbor_loader` samples mini-batches of it.

The names are imported on first use (PEP 562): ``dcomm.graphs.config`` holds the config keys and
imports no torch."""

from __future__ import annotations

from dcomm.lazy import lazy_names

_HOME = {
    **dict.fromkeys(("SplitConfig", "SyntheticConfig", "check_source", "graph_name", "irrelevant_graph_keys"),
                    "dcomm.graphs.config"),
    **dict.fromkeys(("build_graph", "prepare_graph"), "dcomm.graphs.build"),
    **dict.fromkeys(("edge_homophily", "homophilous_graph"), "dcomm.graphs.synthetic"),
    **dict.fromkeys(("apply_split", "check_masks", "random_split"), "dcomm.graphs.splits"),
    **dict.fromkeys(("check_graph", "load_user_graph", "resolve_loader"), "dcomm.graphs.loader"),
    **dict.fromkeys(("TorchNeighborSampler", "neighbor_loader"), "dcomm.graphs.sampling"),
}
__all__ = sorted(_HOME)

__getattr__ = lazy_names(__name__, _HOME)
