"""Schemas of the Cora task's groups: ``conf/task/cora.yaml`` and ``conf/train/cora.yaml``."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

from dcomm.registry import register_config
from dcomm.validate import integer, number, one_of

DATASETS = ("Cora", "CiteSeer", "PubMed")


@dataclass
class CoraTaskConfig:
    """Schema of ``conf/task/cora.yaml``."""

    name: str
    dataset: str

    def __post_init__(self) -> None:
        one_of("task.dataset", self.dataset, DATASETS)

    def prepare(self, data: Any, processed: bool) -> None:
        """Pre-flight: copy and verify the raw files (``processed``: also let PyG process them, once,
        before parallel jobs would each do it); raises :class:`dcomm.data.DataError`."""
        from dcomm.data import load_planetoid, prepare_raw

        (load_planetoid if processed else prepare_raw)(self.dataset, data.root, data.seed_dir, data.verify)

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
        if isinstance(train, CoraTrainConfig) and loss is not None and (loss.lam or loss.rate) \
                and loss.delay + loss.ramp >= train.epochs:
            raise ValueError(f"loss.delay + loss.ramp ({loss.delay + loss.ramp}) must be < train.epochs "
                             f"({train.epochs}): models are selected among epochs at the full lambda")


@register_config("train", "cora")
@dataclass
class CoraTrainConfig:
    """Schema of ``conf/train/cora.yaml``."""

    name: str
    epochs: int
    lr: float
    weight_decay: float
    patience: int
    log_every: int
    threads: int
    checkpoint_every: int

    def __post_init__(self) -> None:
        integer("train.epochs", self.epochs, 1)
        number("train.lr", self.lr, 0, low_open=True)
        number("train.weight_decay", self.weight_decay, 0)
        for key in ("patience", "log_every", "threads", "checkpoint_every"):
            integer(f"train.{key}", getattr(self, key), 0)
