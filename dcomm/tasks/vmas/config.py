"""Schemas of the VMAS task's groups: ``conf/env/vmas.yaml``, ``conf/model/mlpcomm.yaml`` and
``conf/task/vmas.yaml`` (training is ``conf/train/a2c.yaml``, shared with the grid)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Final, Optional

from dcomm.registry import register_config
from dcomm.rl.keys import TOPOLOGIES
from dcomm.rl.config import check_message_entropy
from dcomm.validate import integer, number, one_of

SCENARIO_NAMES: Final[tuple[str, ...]] = ("simple_reference", "simple_speaker_listener")


@register_config("env", "vmas")
@dataclass
class VmasConfig:
    """Schema of ``conf/env/vmas.yaml``."""

    name: str
    scenario: str = "simple_reference"
    num_envs: int = 256
    max_steps: int = 100
    comm: int = 0

    @staticmethod
    def irrelevant_keys(values: Any) -> set[str]:
        """Without the env's own communication (``comm = 0``) the key changes nothing, as before it existed."""
        return set() if values.get("comm") else {"comm"}

    def __post_init__(self) -> None:
        one_of("env.scenario", self.scenario, SCENARIO_NAMES)
        for key in ("num_envs", "max_steps"):
            integer(f"env.{key}", getattr(self, key), 1)
        if isinstance(self.comm, bool) or not isinstance(self.comm, int) or self.comm < 0 or self.comm == 1:
            raise ValueError(f"env.comm must be 0 (off) or an integer >= 2 (symbols of the env's own "
                             f"communication), got {self.comm}")


@register_config("model", "mlpcomm")
@dataclass
class MlpCommModelConfig:
    """Schema of ``conf/model/mlpcomm.yaml``."""

    name: str
    message_size: int = 10
    hidden: int = 128
    critic_hidden: int = 128
    share_params: Optional[bool] = None
    topology: Optional[str] = None
    edges: Optional[list[Any]] = None
    sender_gain: float = 1.0
    receiver_gain: float = 4.0
    receiver_offset: float = 0.5

    def __post_init__(self) -> None:
        for key in ("message_size", "hidden", "critic_hidden"):
            integer(f"model.{key}", getattr(self, key), 1)
        one_of("model.topology", self.topology, TOPOLOGIES, null=True)
        if (self.topology == "graph") != (self.edges is not None):
            raise ValueError("model.edges ([[sender, receiver], ...]) goes with model.topology=graph, and only with it")
        for key in ("sender_gain", "receiver_gain"):
            number(f"model.{key}", getattr(self, key), 0, low_open=True)
        number("model.receiver_offset", self.receiver_offset)


@dataclass
class VmasTaskConfig:
    """Schema of ``conf/task/vmas.yaml``."""

    name: str

    @staticmethod
    def check(objs: Any) -> None:
        loss = objs.get("loss")
        if loss is not None and getattr(loss, "rate", 0.0):
            raise ValueError("loss.rate is not used by task=vmas; set loss.rate=0")
        env, channel = objs.get("env"), objs.get("channel")
        if env is not None and getattr(env, "comm", 0) and channel is not None and channel.name != "none":
            raise ValueError(f"env.comm={env.comm} is the env's own communication, a reference arm: "
                             f"use it with channel=none (got channel={channel.name})")
        if objs.get("teacher") is not None:
            raise ValueError("teacher= distils a graph model's predictions; task=vmas has no teacher")
        check_message_entropy(objs)


__all__ = ["MlpCommModelConfig", "SCENARIO_NAMES", "VmasConfig", "VmasTaskConfig"]
