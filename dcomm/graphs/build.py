"""A task's graph from its config: a Planetoid dataset, the synthetic graph or a user's loader, then
the split. Training and execution (a run's deploy) both build it here, so they see the same graph."""

from __future__ import annotations

from typing import Any

from dcomm.graphs.config import PLANETOID, SYNTHETIC, GraphSource


def prepare_graph(cfg: GraphSource, data: Any, processed: bool) -> None:
    """Pre-flight of the ``dcomm`` command: copy and verify a Planetoid dataset's raw files
    (``processed``: also let PyG process them, once, before parallel jobs would each do it), or import
    a loader (its graph is built by the run). Raises :class:`dcomm.data.DataError`."""
    if cfg.loader is not None:
        from dcomm.graphs.loader import resolve_loader

        resolve_loader(cfg.loader)
    elif cfg.dataset in PLANETOID:
        from dcomm.data import load_planetoid, prepare_raw

        (load_planetoid if processed else prepare_raw)(cfg.dataset, data.root, data.seed_dir, data.verify)


def build_graph(cfg: GraphSource, data: Any, seed: int):
    """The graph of ``cfg`` (a task config with ``dataset``, ``loader``, ``synthetic`` and ``split``),
    with its ``train_mask``, ``val_mask`` and ``test_mask``.

    Args:
        cfg: the task's config (:class:`~dcomm.graphs.config.GraphSource`).
        data: the ``data`` config (``root``, ``seed_dir``, ``verify``) a Planetoid dataset is read with.
        seed: the run's seed, which seeds a random split whose ``task.split.seed`` is null.

    Returns:
        :class:`torch_geometric.data.Data` with ``x`` ``[N, F]``, ``y`` ``[N]``, ``edge_index``
        ``[2, E]`` and the three masks ``[N]``. Neither it nor the split draws from torch's global
        generator.

    Raises:
        DataError: missing or corrupt files, a loader that fails to import or returns no graph, a
            split that does not fit the graph.
    """
    from dcomm.graphs.splits import apply_split

    where = f"task.dataset={cfg.dataset}"
    if cfg.loader is not None:
        from dcomm.graphs.loader import load_user_graph

        graph, where = load_user_graph(cfg.loader), f"task.loader={cfg.loader}"
    elif cfg.dataset == SYNTHETIC:
        from dcomm.graphs.synthetic import homophilous_graph

        s = cfg.synthetic
        graph = homophilous_graph(s.nodes, s.classes, s.degree, s.homophily, s.features, s.signal, s.seed)
    else:
        from dcomm.data import load_planetoid

        graph = load_planetoid(cfg.dataset, data.root, data.seed_dir, data.verify)[0]
    return apply_split(graph, cfg.split, seed, where)


__all__ = ["build_graph", "prepare_graph"]
