"""Schemas of the Cora task's groups: ``conf/task/cora.yaml`` and ``conf/train/cora.yaml``."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping, Optional

from dcomm.graphs.config import SplitConfig, SyntheticConfig, check_source, graph_name, irrelevant_graph_keys
from dcomm.registry import register_config
from dcomm.validate import integer, integers, number, one_of


@dataclass
class CoraTaskConfig:
    """Schema of ``conf/task/cora.yaml``: the graph (``dataset``, ``loader``, ``synthetic``) and its
    ``split`` (:mod:`dcomm.graphs.config`)."""

    name: str
    dataset: str
    loader: Optional[str] = None
    synthetic: SyntheticConfig = field(default_factory=SyntheticConfig)
    split: SplitConfig = field(default_factory=SplitConfig)

    def __post_init__(self) -> None:
        check_source(self)

    @staticmethod
    def irrelevant_keys(values: Mapping[str, Any]) -> set[str]:
        """The graph keys that change nothing (:func:`dcomm.graphs.config.irrelevant_graph_keys`)."""
        return irrelevant_graph_keys(values)

    @property
    def graph(self) -> str:
        """The graph's name in metrics: the dataset, or the loader's path."""
        return graph_name(self)

    def prepare(self, data: Any, processed: bool) -> None:
        """Pre-flight: copy and verify a Planetoid dataset's raw files (``processed``: also let PyG
        process them, once, before parallel jobs would each do it), or import the loader; raises
        :class:`dcomm.data.DataError`."""
        from dcomm.graphs.build import prepare_graph

        prepare_graph(self, data, processed)

    @staticmethod
    def check(objs: Mapping[str, Any]) -> None:
        """Cross-group rules: the model is a graph model (its config builds it); a delayed penalty must
        reach its full weight before the last epoch; the rate term and the dithered prior need a channel
        that can carry them."""
        from dcomm.channels import build_channel
        from dcomm.bits.priors import build_prior
        from dcomm.registry import registry

        model, loss, cfg = objs.get("model"), objs.get("loss"), objs.get("channel")
        if model is not None and not callable(getattr(model, "build", None)):
            graphs = [n for n, e in registry("model").entries.items() if callable(getattr(e.config, "build", None))]
            raise ValueError(f"task=cora trains a graph model (model={' | '.join(graphs)}); "
                             f"got model={getattr(model, 'name', model)}")
        faults = objs.get("faults")
        if faults is not None:
            faults.check_training(rl=False)
        if cfg is not None and model is not None and hasattr(model, "prior"):
            channel = build_channel(cfg)
            prior = build_prior(model.prior, channel, (1,))  # raises for a prior the channel cannot have
            if loss is not None and loss.rate and prior is None:
                raise ValueError(f"loss.rate needs a channel whose symbols a prior can model; "
                                 f"channel {channel.label()!r} has none")
        train = objs.get("train")
        teacher = objs.get("teacher")
        if isinstance(train, CoraTrainConfig) and train.batch is not None and teacher is not None and teacher.weight:
            raise ValueError("teacher distils every node's prediction in one full-batch term: "
                             "train.batch must be null with a teacher")
        if isinstance(train, CoraTrainConfig) and train.partitions is not None:
            check_partitioned(train, objs)
        if isinstance(train, CoraTrainConfig) and loss is not None and (loss.lam or loss.rate) \
                and loss.delay + loss.ramp >= train.epochs:
            raise ValueError(f"loss.delay + loss.ramp ({loss.delay + loss.ramp}) must be < train.epochs "
                             f"({train.epochs}): models are selected among epochs at the full lambda")


@register_config("train", "cora")
@dataclass
class CoraTrainConfig:
    """Schema of ``conf/train/cora.yaml``.

    ``batch`` null trains full-batch; a number trains on mini-batches of that many training (seed)
    nodes, each on the subgraph PyG's ``NeighborLoader`` samples around them with ``fanout[h]``
    in-neighbours per node at hop ``h`` from the seeds (``-1``: all), in an order and with draws seeded
    by ``batch_seed`` (null: the run's seed) (:mod:`dcomm.tasks.cora.minibatch`).

    ``partitions`` null trains in this process; a number ``P`` trains partition-parallel over ``P`` ranks
    (this process is rank 0, the others are spawned), the graph cut by ``partitioner`` (``metis`` or
    ``blocks``), the cut links' messages crossing between ranks over gloo
    (:mod:`dcomm.tasks.cora.partitioned`) as ``wire`` says: ``coded`` (the channel's entropy-coded stream
    under the layer's prior, else its framed stream) or ``fixed`` (an integer per symbol, or ``float32``)
    (:mod:`dcomm.gnn.cut_codec`), each rank's sends held to ``link_mbit`` megabits a second if set
    (:mod:`dcomm.link.throttle`); ``P = 1`` is bit for bit the run in this process."""

    name: str
    epochs: int
    lr: float
    weight_decay: float
    patience: int
    log_every: int
    threads: int
    checkpoint_every: int
    batch: Optional[int] = None
    fanout: list[int] = field(default_factory=lambda: [10, 10])
    batch_seed: Optional[int] = None
    partitions: Optional[int] = None
    partitioner: str = "metis"
    wire: str = "coded"
    link_mbit: Optional[float] = None

    def __post_init__(self) -> None:
        integer("train.epochs", self.epochs, 1)
        number("train.lr", self.lr, 0, low_open=True)
        number("train.weight_decay", self.weight_decay, 0)
        for key in ("patience", "log_every", "threads", "checkpoint_every"):
            integer(f"train.{key}", getattr(self, key), 0)
        integer("train.batch", self.batch, 1, null=True)
        self.fanout = integers("train.fanout", self.fanout, 1, length=2, also=(-1,))  # one per layer
        integer("train.batch_seed", self.batch_seed, 0, null=True)
        integer("train.partitions", self.partitions, 1, null=True)
        one_of("train.partitioner", self.partitioner, ("metis", "blocks"))
        one_of("train.wire", self.wire, ("coded", "fixed"))
        if self.link_mbit is not None:
            self.link_mbit = number("train.link_mbit", self.link_mbit, 0, low_open=True)

    @staticmethod
    def irrelevant_keys(values: Mapping[str, Any]) -> set[str]:
        """Full-batch (``batch`` null) samples nothing: the run is the one from before mini-batches; one
        partition (or none) is the run in one process, bit for bit."""
        drop = set() if values.get("batch") is not None else {"batch", "fanout", "batch_seed"}
        one = values.get("partitions") in (None, 1)
        return drop | {"partitions", "partitioner", "wire", "link_mbit"} if one else drop


def check_partitioned(train: "CoraTrainConfig", objs: Mapping[str, Any]) -> None:
    """What partition-parallel training (``train.partitions``) does not do yet, refused in one line."""
    faults, teacher, model = objs.get("faults"), objs.get("teacher"), objs.get("model")
    if train.batch is not None:
        raise ValueError("train.partitions trains full-batch: train.batch must be null")
    if teacher is not None and teacher.weight:
        raise ValueError("train.partitions does not distil a teacher yet: teacher must be null")
    if faults is not None and getattr(faults, "active", False):
        raise ValueError("train.partitions does not take faults yet: faults=none")
    for key in ("prior", "rate_prior"):
        if getattr(model, key, None) not in (None, "factorized"):
            raise ValueError(f"train.partitions fits the priors from symbol counts summed over the ranks: "
                             f"model.{key} must be factorized, got {getattr(model, key)}")


@register_config("teacher", "real")
@dataclass
class TeacherConfig:
    """Schema of ``conf/teacher/real.yaml``: distillation from a trained teacher (``teacher=real``).

    The student's loss gains ``weight * T^2 * KL(p_T || q_T)``, averaged over every node of the graph, where
    ``p_T`` is the teacher's softmax at temperature ``T`` (the mean over ``ensemble`` teachers) and ``q_T``
    the student's. A teacher is the run ``dcomm <overrides> seed=S`` on the student's task and data, for
    ``S`` = the student's seed, then ``S + 1000``, ... (:mod:`dcomm.tasks.cora.distill`)."""

    name: str = "real"
    weight: float = 1.0
    temperature: float = 2.0
    ensemble: int = 1
    overrides: list[str] = field(default_factory=lambda: ["channel=real"])

    @staticmethod
    def irrelevant_keys(values: Mapping[str, Any]) -> set[str]:
        """At ``weight = 0`` the teacher is never trained: the run is the one without ``teacher``."""
        return set() if values.get("weight") else {"name", "weight", "temperature", "ensemble", "overrides"}

    def __post_init__(self) -> None:
        number("teacher.weight", self.weight, 0)
        number("teacher.temperature", self.temperature, 0, low_open=True)
        integer("teacher.ensemble", self.ensemble, 1)
        bad = [o for o in self.overrides if not isinstance(o, str) or "=" not in o
               or o.split("=", 1)[0].lstrip("+~").split(".")[0] in ("teacher", "seed", "task", "data")]
        if bad:
            raise ValueError(f"teacher.overrides: each must be 'group=option' or 'group.key=value' outside teacher, "
                             f"seed, task and data (the student's own); got {bad[0]!r}")
