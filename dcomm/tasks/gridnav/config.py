"""Schemas of the grid task's groups: ``conf/task/gridnav.yaml`` and ``conf/train/a2c.yaml`` (the env's,
:class:`~dcomm.tasks.gridnav.env.GridNavConfig`, sits beside the env, registered there)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping



@dataclass
class GridNavTaskConfig:
    """Schema of ``conf/task/gridnav.yaml``."""

    name: str
    target_ratio: float
    stop_at_target: bool = False

    def __post_init__(self) -> None:
        if not self.target_ratio >= 1.0:
            raise ValueError(f"task.target_ratio must be a float >= 1, got {self.target_ratio}")

    @staticmethod
    def check(objs: Mapping[str, Any]) -> None:
        """Cross-group rules: the grid trains no rate term (its priors are fitted on held-out episodes),
        and a message-entropy bonus needs a channel that sends symbols."""
        loss = objs.get("loss")
        if loss is not None and getattr(loss, "rate", 0.0):
            raise ValueError("loss.rate is not used by task=gridnav (its entropy-coded bits are measured "
                             "under priors fitted on held-out episodes); set loss.rate=0")
        check_message_entropy(objs)


def check_message_entropy(objs: Mapping[str, Any]) -> None:
    """``train.msg_entropy_coeff`` needs a channel with symbols (it is their entropy); training's
    faults are flips and erasures (a delay needs the previous step's message, only execution has it)."""
    from dcomm.channels import build_channel

    faults = objs.get("faults")
    if faults is not None:
        faults.check_training(rl=True)

    train, channel = objs.get("train"), objs.get("channel")
    if train is not None and channel is not None and getattr(train, "msg_entropy_coeff", 0.0) \
            and build_channel(channel).alphabet_size is None:
        raise ValueError(f"train.msg_entropy_coeff needs a channel that sends symbols; channel={channel.name} "
                         "sends none (set train.msg_entropy_coeff=0)")
