"""VMAS tasks (``simple_reference``, ``simple_speaker_listener``) whose agents talk only through a dcomm
channel (TorchRL, A2C/PPO). VMAS itself is imported only when a run builds its env."""

from dcomm.tasks.vmas.config import MlpCommModelConfig, VmasConfig, VmasTaskConfig
from dcomm.tasks.vmas.task import EVAL_SEED_OFFSET, FIELDS, VmasTask, evaluate, expand_done, make_env

__all__ = ["EVAL_SEED_OFFSET", "FIELDS", "MlpCommModelConfig", "VmasConfig", "VmasTask", "VmasTaskConfig",
           "evaluate", "expand_done", "make_env"]
