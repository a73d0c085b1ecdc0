"""VMAS tasks (``simple_reference``, ``simple_speaker_listener``) whose agents talk only through a dcomm
channel (TorchRL, A2C/PPO). VMAS itself is imported only when a run builds its env.

Importing the package registers the task's configs and, by path, its Task class (imported when a run
builds it); the other names are imported on first use."""

from __future__ import annotations

from dcomm.lazy import lazy_names
from dcomm.rl.config import A2CTrainConfig  # noqa: F401  (registers train=a2c)
from dcomm.tasks.vmas.config import MlpCommModelConfig, VmasConfig, VmasTaskConfig
from dcomm.registry import TASKS

TASKS.register_lazy("vmas", VmasTaskConfig, "dcomm.tasks.vmas.task:VmasTask")

_HOME = {
    **dict.fromkeys(("EVAL_SEED_OFFSET", "FIELDS", "VmasTask", "evaluate", "expand_done", "make_env"),
                    "dcomm.tasks.vmas.task"),
}
__all__ = ["EVAL_SEED_OFFSET", "FIELDS", "MlpCommModelConfig", "VmasConfig", "VmasTask", "VmasTaskConfig",
           "evaluate", "expand_done", "make_env"]

__getattr__ = lazy_names(__name__, _HOME)
