"""Structured configs: one schema per component, registered with Hydra's ConfigStore.

Defaults live in the commented YAML under ``conf/``; the dataclasses give types and ranges.
A group's YAML pulls its schema through its defaults list (``<name>_schema``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from hydra.core.config_store import ConfigStore
from omegaconf import DictConfig, OmegaConf

from dcomm.channels import CHANNELS
from dcomm.data import DataConfig
from dcomm.gnn.model import GATConfig
from dcomm.rl.agents import CommModelConfig
from dcomm.rl.env import GridNavConfig
from dcomm.tasks.gridnav import A2CTrainConfig, GridNavTaskConfig
from dcomm.tracking import LOGGERS


class ConfigError(ValueError):
    """A config value that is out of range or inconsistent; the message names the key."""


@dataclass
class LengthLossConfig:
    """Schema of ``conf/loss/length.yaml``."""

    name: str
    lam: float
    delay: int
    ramp: int

    def __post_init__(self) -> None:
        if not self.lam >= 0:
            raise ValueError(f"loss.lam must be a float >= 0, got {self.lam}")
        for key in ("delay", "ramp"):
            value = getattr(self, key)
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                raise ValueError(f"loss.{key} must be an integer >= 0, got {value}")

    def weight(self, progress: int) -> float:
        """Penalty weight after ``progress`` epochs (Cora) or env steps (RL): 0 for ``delay``,
        then linear up to ``lam`` over ``ramp``."""
        if progress < self.delay:
            return 0.0
        if self.ramp == 0:
            return self.lam
        return self.lam * min(1.0, (progress - self.delay) / self.ramp)


@dataclass
class CoraTaskConfig:
    """Schema of ``conf/task/cora.yaml``."""

    name: str
    dataset: str

    def __post_init__(self) -> None:
        if self.dataset not in ("Cora", "CiteSeer", "PubMed"):
            raise ValueError(f"task.dataset must be one of Cora, CiteSeer, PubMed; got {self.dataset!r}")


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
        if self.epochs < 1:
            raise ValueError(f"train.epochs must be an integer >= 1, got {self.epochs}")
        if not self.lr > 0:
            raise ValueError(f"train.lr must be > 0, got {self.lr}")
        if self.weight_decay < 0:
            raise ValueError(f"train.weight_decay must be >= 0, got {self.weight_decay}")
        for key in ("patience", "log_every", "threads", "checkpoint_every"):
            if getattr(self, key) < 0:
                raise ValueError(f"train.{key} must be an integer >= 0, got {getattr(self, key)}")


SCHEMAS: dict[str, dict[str, type]] = {
    "channel": {name: cfg for name, (_, cfg) in CHANNELS.items()},
    "env": {"gridnav": GridNavConfig},
    "logger": {name: cfg for name, (_, cfg) in LOGGERS.items()},
    "loss": {"length": LengthLossConfig},
    "model": {"gat": GATConfig, "ffcomm": CommModelConfig},
    "task": {"cora": CoraTaskConfig, "gridnav": GridNavTaskConfig},
    "train": {"cora": CoraTrainConfig, "a2c": A2CTrainConfig},
}


def register_schemas(extra: dict[str, dict[str, type]] | None = None) -> None:
    """Store every schema as ``<group>/<name>_schema`` (idempotent)."""
    cs = ConfigStore.instance()
    for group, items in {**SCHEMAS, **(extra or {})}.items():
        for name, node in items.items():
            cs.store(group=group, name=f"{name}_schema", node=node)
    cs.store(name="data_schema", node=DataConfig, group="data")


def to_objects(cfg: DictConfig) -> dict[str, Any]:
    """Instantiate every group's dataclass (runs range checks); raise :class:`ConfigError`."""
    out: dict[str, Any] = {}
    for key in ("resume", "progress"):  # top-level switches of the run lifecycle (dcomm/runs.py)
        value = cfg.get(key) if isinstance(cfg, DictConfig) else None
        if value is not None and not isinstance(value, bool):
            raise ConfigError(f"{key} must be true, false or null; got {value!r}")
    for group in ("task", "channel", "loss", "model", "train", "data", "env", "logger"):
        if group not in cfg:
            continue
        node = cfg[group]
        try:
            out[group] = OmegaConf.to_object(node) if OmegaConf.get_type(node) is not dict else node
        except ValueError as exc:
            raise ConfigError(str(exc)) from exc
        except Exception as exc:  # OmegaConf's MissingMandatoryValue, ValidationError, ...
            raise ConfigError(f"{group}: {str(exc).splitlines()[0]}") from exc
    train, loss = out.get("train"), out.get("loss")
    if getattr(train, "name", None) == "cora" and loss is not None and loss.lam \
            and loss.delay + loss.ramp >= train.epochs:
        raise ConfigError(f"loss.delay + loss.ramp ({loss.delay + loss.ramp}) must be < train.epochs "
                          f"({train.epochs}): models are selected among epochs at the full lambda")
    return out
