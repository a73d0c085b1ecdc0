"""The graph keys of a node-classification task's config (``task.dataset``, ``task.loader``,
``task.synthetic.*``, ``task.split.*``): schemas, value checks and which keys change nothing.

Light to import (no torch): the ``dcomm`` command checks these values before anything heavy loads.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any, Mapping, Optional, Protocol, Union

from dcomm.validate import integer, number, one_of

PLANETOID = ("Cora", "CiteSeer", "PubMed")
SYNTHETIC = "synthetic"
DATASETS = (*PLANETOID, SYNTHETIC)
SPLIT_KINDS = ("standard", "random")
DEFAULT_DATASET = "Cora"


def _share_or_count(key: str, value: Any) -> None:
    """A share in ``(0, 1)`` (a float) or a count ``>= 1`` (an int)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) \
            or (isinstance(value, int) and value < 1) or (isinstance(value, float) and not 0 < value < 1):
        raise ValueError(f"{key} must be a share in (0, 1) or a count >= 1, got {value!r}")


def pair_counts(nodes: int, classes: int) -> tuple[int, int]:
    """Node pairs within a class and across classes when ``nodes`` are dealt into ``classes`` as evenly
    as possible (the sizes of :func:`dcomm.graphs.synthetic.homophilous_graph`)."""
    small, extra = divmod(nodes, classes)
    within = (classes - extra) * small * (small - 1) // 2 + extra * (small + 1) * small // 2
    return within, nodes * (nodes - 1) // 2 - within


def edge_counts(nodes: int, degree: float, homophily: float) -> tuple[int, int]:
    """Undirected edges within and across classes for a mean degree and an edge homophily."""
    edges = round(nodes * degree / 2)
    within = round(homophily * edges)
    return within, edges - within


@dataclass
class SyntheticConfig:
    """Schema of ``task.synthetic``: a seeded homophilous graph (:func:`~dcomm.graphs.synthetic.homophilous_graph`).

    ``degree`` is the mean number of neighbours (``edge_index`` holds ``nodes * degree`` entries),
    ``homophily`` the fraction of edges within a class, ``signal`` the length of each class's feature
    mean in units of the per-feature noise (0: features say nothing about the class). ``seed`` draws
    the graph, so every run seed sees the same one unless it is changed."""

    nodes: int = 1000
    classes: int = 4
    degree: float = 8.0
    homophily: float = 0.8
    features: int = 128
    signal: float = 1.0
    seed: int = 0

    def __post_init__(self) -> None:
        integer("task.synthetic.nodes", self.nodes, 2)
        integer("task.synthetic.classes", self.classes, 2, self.nodes)
        number("task.synthetic.degree", self.degree, 0, low_open=True)
        number("task.synthetic.homophily", self.homophily, 0, 1)
        integer("task.synthetic.features", self.features, 1)
        number("task.synthetic.signal", self.signal, 0)
        integer("task.synthetic.seed", self.seed, 0)
        within, across = edge_counts(self.nodes, self.degree, self.homophily)
        if within + across < 1:
            raise ValueError(f"task.synthetic.degree={self.degree} gives {self.nodes} nodes no edge")
        have_within, have_across = pair_counts(self.nodes, self.classes)
        for kind, want, have in (("within", within, have_within), ("across", across, have_across)):
            if want > have:
                raise ValueError(f"task.synthetic asks for {want} edges {kind} classes, but {self.nodes} nodes in "
                                 f"{self.classes} classes have only {have} such pairs: lower task.synthetic.degree "
                                 f"or move task.synthetic.homophily")


@dataclass
class SplitConfig:
    """Schema of ``task.split``: ``standard`` keeps the graph's own masks (Planetoid's public split, a
    loader's masks); ``random`` draws ``train_per_class`` training nodes of each class (None: every
    node outside validation and test), then ``val`` and ``test`` nodes (a share of all nodes, or a
    count) among the rest, seeded by ``seed`` (None: the run's seed)."""

    kind: str = "standard"
    test: Union[int, float] = 0.2
    val: Union[int, float] = 0.1
    train_per_class: Optional[int] = 20
    seed: Optional[int] = None

    def __post_init__(self) -> None:
        one_of("task.split.kind", self.kind, SPLIT_KINDS)
        _share_or_count("task.split.test", self.test)
        _share_or_count("task.split.val", self.val)
        shares = [v for v in (self.test, self.val) if isinstance(v, float)]
        if sum(shares) >= 1:
            raise ValueError(f"task.split.test + task.split.val must leave nodes to train on, got shares "
                             f"{self.test!r} + {self.val!r}")
        integer("task.split.train_per_class", self.train_per_class, 1, null=True)
        integer("task.split.seed", self.seed, 0, null=True)


class GraphSource(Protocol):
    """What :func:`dcomm.graphs.build.build_graph` reads from a task's config."""

    dataset: str
    loader: Optional[str]
    synthetic: SyntheticConfig
    split: SplitConfig


def nested(cls: type, value: Any) -> Any:
    """``value`` as a ``cls`` (a run's stored config holds plain dicts)."""
    if isinstance(value, Mapping):
        return cls(**value)
    if not isinstance(value, cls):
        raise ValueError(f"expected a mapping of {cls.__name__} keys, got {value!r}")
    return value


def check_source(cfg: GraphSource) -> None:
    """Value checks of the graph keys; converts stored dicts into the nested dataclasses in place."""
    cfg.synthetic = nested(SyntheticConfig, cfg.synthetic)
    cfg.split = nested(SplitConfig, cfg.split)
    one_of("task.dataset", cfg.dataset, DATASETS)
    if cfg.loader is not None:
        if not isinstance(cfg.loader, str) or cfg.loader.count(":") != 1 or not all(cfg.loader.split(":")):
            raise ValueError(f"task.loader must be null or 'package.module:function', got {cfg.loader!r}")
        if cfg.dataset != DEFAULT_DATASET:
            raise ValueError(f"task.loader and task.dataset={cfg.dataset} both name the graph: set one "
                             f"(task.dataset is not read when task.loader is set)")
    elif cfg.dataset == SYNTHETIC and cfg.split.kind == "standard":
        raise ValueError("task.dataset=synthetic has no standard split: set task.split.kind=random")


def graph_name(cfg: GraphSource) -> str:
    """The graph's name in metrics: the dataset, or the loader's path."""
    return cfg.loader if cfg.loader is not None else cfg.dataset


def irrelevant_graph_keys(values: Mapping[str, Any]) -> set[str]:
    """Graph keys that change nothing, left out of a run's identity (as before they existed): no
    loader, a loader's dataset, the synthetic graph's keys of another source, and a standard split's
    keys (see :func:`dcomm.config.effective_config`)."""
    loader = values.get("loader")
    drop = {"dataset", SYNTHETIC} if loader is not None else {"loader"}
    if values.get("dataset") != SYNTHETIC:
        drop.add(SYNTHETIC)
    split = values.get("split")
    split = asdict(split) if isinstance(split, SplitConfig) else split
    if not split or split.get("kind", "standard") == "standard":
        drop.add("split")
    return drop


__all__ = ["DATASETS", "DEFAULT_DATASET", "GraphSource", "PLANETOID", "SPLIT_KINDS", "SYNTHETIC", "SplitConfig",
           "SyntheticConfig", "check_source", "edge_counts", "graph_name", "irrelevant_graph_keys", "nested",
           "pair_counts"]
