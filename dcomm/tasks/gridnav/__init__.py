"""Grid navigation: two robots that must tell each other where their goals are (TorchRL, A2C/PPO)."""

from dcomm.rl.config import A2CTrainConfig
from dcomm.tasks.gridnav.config import GridNavTaskConfig
from dcomm.tasks.gridnav.evaluation import EpisodeStats, entropy_bits, evaluate, vocabulary_bits, wire_bits
from dcomm.tasks.gridnav.task import EVAL_SEED_OFFSET, FIELDS, GridNavTask, build, update

__all__ = ["A2CTrainConfig", "EVAL_SEED_OFFSET", "EpisodeStats", "FIELDS", "GridNavTask", "GridNavTaskConfig", "build",
           "entropy_bits", "evaluate", "update", "vocabulary_bits", "wire_bits"]
