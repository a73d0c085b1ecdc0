"""A finished VMAS run at execution: the trained agents over the run's VMAS scenario."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import torch

from dcomm.checkpoint import MODEL_FILE, load_checkpoint
from dcomm.deploy.team import TeamRun


def load(path: Path, objs: dict[str, Any]) -> TeamRun:
    """The run in ``path``: its policy (parameters loaded, eval mode) and its env. A run that talks
    through the env's own communication (``env.comm``) has no messages to send between processes."""
    from dcomm.channels import build_channel
    from dcomm.rl.onpolicy import make_loss
    from dcomm.tasks.vmas.task import build_agents, make_env

    state = load_checkpoint(path / MODEL_FILE, objs["task"].name)
    torch.manual_seed(0)  # the modules' initial values are overwritten by the state below
    channel = build_channel(objs["channel"])
    env = make_env(dataclasses.replace(objs["env"], num_envs=1), 0)  # for its specs only
    actor, policy, critic = build_agents(objs, env, channel)
    loss = make_loss(objs["train"], actor, critic)[0]
    loss.load_state_dict(state["model"])
    channel.set_state(state["channel"])
    policy.eval()
    apart = None
    if getattr(objs["env"], "comm", 0):
        apart = ("this VMAS run talks through the env's own communication (env.comm), which stays inside the "
                 "env's process: dcomm-eval measures it, dcomm-deploy has no messages to send")
    return TeamRun(path, objs, policy, lambda episodes, seed: make_env(dataclasses.replace(objs["env"],
                                                                                         num_envs=episodes), seed),
                   apart=apart)


__all__ = ["load"]
