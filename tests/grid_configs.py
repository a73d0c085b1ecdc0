"""Small grid-task configs shared by the RL agent and gridnav task tests (``tests/`` is on ``sys.path``)."""

from __future__ import annotations

from dcomm.tasks.gridnav.env import GridNavConfig
from dcomm.tasks.gridnav.agents import CommModelConfig

SIZE = 5


def model_cfg(**over) -> CommModelConfig:
    return CommModelConfig(**{"name": "ffcomm", "message_size": 6, "conv1": 4, "conv2": 8, "hidden": 32,
                              "critic_hidden": 32, "sender_gain": 1.0, "receiver_gain": 4.0, **over})


def env_cfg(**over) -> GridNavConfig:
    return GridNavConfig(**{"name": "gridnav", "size": SIZE, "agents": 2, "max_steps": 20, "num_envs": 16,
                            "w_progress": 1.0, "w_step": 0.1, "w_stay": 0.1, **over})
