"""Schemas of the grid task's groups: ``conf/task/gridnav.yaml`` and ``conf/train/a2c.yaml`` (the env's,
:class:`~dcomm.tasks.gridnav.env.GridNavConfig`, sits beside the env, registered there)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

from dcomm.rl.config import check_message_entropy
from dcomm.validate import number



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
        check_message_entropy(objs)
