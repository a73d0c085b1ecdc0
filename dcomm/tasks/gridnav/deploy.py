"""A finished grid run at execution: the trained robots over the grid env, scored against shortest paths."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import torch

from dcomm.checkpoint import MODEL_FILE, load_checkpoint
from dcomm.deploy.base import Score
from dcomm.deploy.team import TeamRun

SCORE = Score("return_over_oracle", "return / oracle return",
              "the same evaluation episodes at every rate; team return over the shortest paths' return")


def load(path: Path, objs: dict[str, Any]) -> TeamRun:
    """The run in ``path``: its policy (parameters loaded, eval mode) and its env."""
    from dcomm.tasks.gridnav.env import GridNavEnv
    from dcomm.tasks.gridnav.task import build

    state = load_checkpoint(path / MODEL_FILE, objs["task"].name)
    torch.manual_seed(0)  # the modules' initial values are overwritten by the state below
    env, channel, actor, policy, critic, loss, gae, opt = build(objs, seed=0)
    loss.load_state_dict(state["model"])
    channel.set_state(state["channel"])
    policy.eval()

    def make_env(episodes: int, seed: int) -> GridNavEnv:
        return GridNavEnv.from_config(dataclasses.replace(objs["env"], num_envs=episodes), seed=seed)

    return TeamRun(path, objs, policy, make_env, score=SCORE)


__all__ = ["SCORE", "load"]
