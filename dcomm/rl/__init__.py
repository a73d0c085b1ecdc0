"""Reinforcement learning: the two-robot grid-navigation environment, the communication component
(:mod:`dcomm.rl.comm`) and the shared actor-critic update (:mod:`dcomm.rl.train`)."""

from dcomm.rl.dynamics import (
    ACTIONS,
    NUM_ACTIONS,
    NUM_AGENTS,
    RewardWeights,
    manhattan,
    observe_plain,
    oracle_return,
    step_plain,
)
from dcomm.rl.env import GROUP, GridNavConfig, GridNavEnv

__all__ = [
    "ACTIONS",
    "GROUP",
    "NUM_ACTIONS",
    "NUM_AGENTS",
    "GridNavConfig",
    "GridNavEnv",
    "RewardWeights",
    "manhattan",
    "observe_plain",
    "oracle_return",
    "step_plain",
]
