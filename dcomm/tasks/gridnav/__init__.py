"""Grid navigation: two robots that must tell each other where their goals are (TorchRL, A2C/PPO).

Importing the package registers the task's configs and, by path, its Task class (imported when a run
builds it); the other names are imported on first use."""

from __future__ import annotations

import importlib
from typing import Any

from dcomm.rl.config import A2CTrainConfig
from dcomm.tasks.gridnav.config import CommModelConfig, GridNavConfig, GridNavTaskConfig
from dcomm.registry import TASKS

TASKS.register_lazy("gridnav", GridNavTaskConfig, "dcomm.tasks.gridnav.task:GridNavTask")

_HOME = {"EpisodeStats": "dcomm.tasks.gridnav.evaluation", "entropy_bits": "dcomm.tasks.gridnav.evaluation", "evaluate": "dcomm.tasks.gridnav.evaluation", "vocabulary_bits": "dcomm.tasks.gridnav.evaluation", "wire_bits": "dcomm.tasks.gridnav.evaluation", "EVAL_SEED_OFFSET": "dcomm.tasks.gridnav.task", "FIELDS": "dcomm.tasks.gridnav.task", "GridNavTask": "dcomm.tasks.gridnav.task", "build": "dcomm.tasks.gridnav.task", "update": "dcomm.tasks.gridnav.task"}
__all__ = sorted([*_HOME, 'A2CTrainConfig', 'CommModelConfig', 'GridNavConfig', 'GridNavTaskConfig'])


def __getattr__(name: str) -> Any:
    if name in _HOME:
        return getattr(importlib.import_module(_HOME[name]), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
