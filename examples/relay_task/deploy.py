"""A trained relay at execution: the sender and the receiver as two agents of a team
(:class:`dcomm.deploy.team.TeamRun`), over :class:`~relay_task.env.RelayEnv`. With this module named
in the task's ``execution``, ``dcomm-eval``, ``dcomm-deploy`` (each agent its own process) and
``dcomm-robustness`` run a relay run; its score is the team's mean return, the share of items named."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Optional

import torch
from torch import Tensor, nn

from dcomm.channels import build_channel
from dcomm.checkpoint import MODEL_FILE, load_checkpoint
from dcomm.deploy.base import Score
from dcomm.deploy.team import TeamRun
from dcomm.rl.comm import Communication, Topology
from dcomm.rl.keys import GROUP

SCORE = Score("mean_return", "share of items named", "the same games at every rate; 1 when the receiver names the item")


class RelayPolicy(nn.Module):
    """The trained :class:`~relay_task.Relay` split at its channel: agent 0 speaks its item, agent 1
    acts on what it received (the ``speak``/``act``/``comm`` of :class:`dcomm.deploy.agent.Speaker`)."""

    def __init__(self, model: nn.Module, items: int) -> None:
        super().__init__()
        self.model, self.items = model, items
        n = model.receiver.in_features
        self.comm = Communication(model.channel, n, Topology.graph(2, [[0, 1]]), codec=model.codec, group=GROUP)

    def speak(self, obs: Tensor, index: Optional[int] = None) -> tuple[Optional[Tensor], Tensor]:
        if index == 0:
            return None, self.model.sender(obs.argmax(-1))
        return None, torch.zeros(obs.shape[0], self.model.sender.embedding_dim)

    def act(self, h: Optional[Tensor], received: Tensor, index: Optional[int] = None) -> Tensor:
        if index == 1:
            return self.model.receiver(received)
        return torch.zeros(received.shape[0], self.items)


def load(path: Path, objs: dict[str, Any]) -> TeamRun:
    """The relay run in ``path``, its parameters loaded."""
    from relay_task import Relay
    from relay_task.env import RelayEnv

    state = load_checkpoint(path / MODEL_FILE, objs["task"].name)
    channel = build_channel(objs["channel"])
    model = Relay(objs["task"].items, channel, objs["model"])
    model.load_state_dict(state["model"])
    channel.set_state(state["channel"])
    policy = RelayPolicy(model.eval(), objs["task"].items)
    items = objs["task"].items
    return TeamRun(path, objs, policy, lambda episodes, seed: RelayEnv(items=items, num_envs=episodes, seed=seed),
                   score=SCORE)


__all__ = ["RelayPolicy", "SCORE", "load"]
