"""Grid navigation: two robots that must tell each other where their goals are (TorchRL, A2C/PPO).

Importing the package registers the task's configs and, by path, its Task class (imported when a run
builds it); the other names are imported on first use."""

from __future__ import annotations

from dcomm.lazy import lazy_names
from dcomm.rl.config import A2CTrainConfig
from dcomm.tasks.gridnav.config import CommModelConfig, GridNavConfig, GridNavTaskConfig
from dcomm.registry import TASKS

TASKS.register_lazy("gridnav", GridNavTaskConfig, "dcomm.tasks.gridnav.task:GridNavTask")

_HOME = {
    **dict.fromkeys(("EpisodeStats", "entropy_bits", "evaluate", "vocabulary_bits", "message_code_bits"),
                    "dcomm.tasks.gridnav.evaluation"),
    **dict.fromkeys(("EVAL_SEED_OFFSET", "FIELDS", "GridNavTask", "build", "update"), "dcomm.tasks.gridnav.task"),
}
__all__ = ["A2CTrainConfig", "CommModelConfig", "EVAL_SEED_OFFSET", "EpisodeStats", "FIELDS", "GridNavConfig",
           "GridNavTask", "GridNavTaskConfig", "build", "entropy_bits", "evaluate", "update", "vocabulary_bits",
           "message_code_bits"]

__getattr__ = lazy_names(__name__, _HOME)
