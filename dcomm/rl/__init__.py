"""Reinforcement-learning experiment: the two-robot grid-navigation environment."""

from dcomm.rl.env import (
    ACTIONS,
    GROUP,
    NUM_ACTIONS,
    NUM_AGENTS,
    GridNavConfig,
    GridNavEnv,
    RewardWeights,
    manhattan,
    observe_plain,
    oracle_return,
    step_plain,
)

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
