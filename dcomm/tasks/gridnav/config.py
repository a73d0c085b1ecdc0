"""Schemas of the grid task's groups: ``conf/task/gridnav.yaml``, ``conf/env/gridnav.yaml`` and
``conf/model/ffcomm.yaml`` (the trainer's, ``conf/train/a2c.yaml``, is :mod:`dcomm.rl.config`). Light to
import (no TorchRL), so registering them costs nothing."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Final, Mapping

from dcomm.registry import register_config
from dcomm.rl.config import check_message_entropy
from dcomm.tasks.gridnav.dynamics import NUM_AGENTS, RewardWeights
from dcomm.validate import integer, number, one_of


@dataclass
class GridNavTaskConfig:
    """Schema of ``conf/task/gridnav.yaml``."""

    name: str
    target_ratio: float
    stop_at_target: bool = False

    def __post_init__(self) -> None:
        number("task.target_ratio", self.target_ratio, 1)

    @staticmethod
    def check(objs: Mapping[str, Any]) -> None:
        """Cross-group rules: the grid trains no rate term (its priors are fitted on held-out episodes),
        and a message-entropy bonus needs a channel that sends symbols."""
        loss = objs.get("loss")
        if loss is not None and getattr(loss, "rate", 0.0):
            raise ValueError("loss.rate is not used by task=gridnav (its entropy-coded bits are measured "
                             "under priors fitted on held-out episodes); set loss.rate=0")
        if objs.get("teacher") is not None:
            raise ValueError("teacher= distils a graph model's predictions; task=gridnav has no teacher")
        check_message_entropy(objs)


@register_config("env", "gridnav")
@dataclass
class GridNavConfig:
    """Schema of ``conf/env/gridnav.yaml`` (defaults live in the YAML)."""

    name: str
    size: int
    agents: int
    max_steps: int
    num_envs: int
    w_progress: float
    w_step: float
    w_stay: float

    def __post_init__(self) -> None:
        for key, low in (("size", 2), ("max_steps", 1), ("num_envs", 1)):
            integer(f"env.{key}", getattr(self, key), low)
        if self.agents != NUM_AGENTS:
            raise ValueError(f"env.agents must be 2 (only 2 robots are supported), got {self.agents}")
        for key in ("w_progress", "w_step", "w_stay"):
            number(f"env.{key}", getattr(self, key), 0)

    @property
    def weights(self) -> RewardWeights:
        return RewardWeights(float(self.w_progress), float(self.w_step), float(self.w_stay))


MESSAGE_FROM: Final[tuple[str, ...]] = ("observation", "goal")  # the values of model.message_from


@register_config("model", "ffcomm")
@dataclass
class CommModelConfig:
    """Schema of ``conf/model/ffcomm.yaml``."""

    name: str
    message_size: int
    conv1: int
    conv2: int
    hidden: int
    critic_hidden: int
    sender_gain: float
    receiver_gain: float
    message_from: str = "observation"  # one of MESSAGE_FROM (a str for OmegaConf)
    receiver_offset: float = 0.5

    def __post_init__(self) -> None:
        one_of("model.message_from", self.message_from, MESSAGE_FROM)
        for key in ("message_size", "conv1", "conv2", "hidden", "critic_hidden"):
            integer(f"model.{key}", getattr(self, key), 1)
        number("model.receiver_offset", self.receiver_offset)
        for key in ("sender_gain", "receiver_gain"):
            number(f"model.{key}", getattr(self, key), 0, low_open=True)


__all__ = ["CommModelConfig", "GridNavConfig", "GridNavTaskConfig", "MESSAGE_FROM"]
