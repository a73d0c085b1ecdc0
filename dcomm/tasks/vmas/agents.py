"""Communicating MLP agents for vector-observation multi-agent envs (VMAS), around the
:class:`~dcomm.rl.comm.Communication` component.

For agent ``i``: ``h_i = encoder_i(o_i)`` (one hidden layer, tanh), the message head
``a_i = sender_i(h_i)``; the component sends every ``a_i`` through the channel and hands agent ``i``
the decoded messages of the agents it hears, ``r_i``; a receiver reads them (per-sender slots, or a mean or
attention pooling over any number, ``model.receiver``, :mod:`dcomm.rl.receivers`) and the action head maps
``[h_i, receiver(h_i, r_i)]`` to action logits. With ``share_params`` every agent runs the same weights (TorchRL's
:class:`~torchrl.modules.MultiAgentMLP`, else one set per agent). The critic is centralised: one
MLP over all agents' observations gives each agent's value.
"""

from __future__ import annotations

import torch
from tensordict.nn import TensorDictModule
from typing import Optional

from torch import Tensor, nn
from torchrl.modules import MultiAgentMLP, ProbabilisticActor

from dcomm.channels import Channel
from dcomm.channels.transceiver import Transceiver
from dcomm.link.faults import FaultConfig
from dcomm.rl.keys import LOGITS, MESSAGE, MSG_LOG_PROB, OBS
from dcomm.rl.policy import CommAgent, MessageCategorical
from dcomm.rl.comm import Communication, Topology
from dcomm.rl.receivers import build_receiver
from dcomm.rl.keys import GROUP
from dcomm.rl.keys import ACTION, VALUE
from dcomm.tasks.vmas.config import MlpCommModelConfig


def _mlp(n_in: int, n_out: int, agents: int, share: bool, hidden: int, depth: int, centralised: bool = False):
    return MultiAgentMLP(n_in, n_out, agents, centralized=centralised, share_params=share, depth=depth,
                         num_cells=hidden, activation_class=nn.Tanh)


class MlpCommPolicy(CommAgent):
    """Encoder, sender head, :attr:`comm`, action head. Reads ``("agents", "observation")``
    ``(..., A, obs)``; writes the message, what :attr:`comm` writes, and ``("agents", "logits")``."""

    def __init__(self, obs_size: int, actions: int, agents: int, comm: Communication, hidden: int,
                 share: bool, receiver: str = "slots") -> None:
        super().__init__()
        self.comm = comm
        self.encoder = _mlp(obs_size, hidden, agents, share, hidden, depth=0)
        self.sender = _mlp(hidden, comm.sender_width, agents, share, hidden, depth=0)
        self.receiver = build_receiver(receiver, comm.n, comm.topology.fan_in, hidden, agents, share)
        self.action_head = _mlp(hidden + self.receiver.width, actions, agents, share, hidden, depth=1)
        self.in_keys = [OBS, *comm.in_keys[1:]]
        self.out_keys = [MESSAGE, *comm.out_keys, LOGITS]

    @property
    def channel(self) -> Channel:
        return self.comm.channel

    @property
    def last_sender_input(self):
        return self.comm.last_sender_input

    @property
    def last_symbols(self):
        return self.comm.last_symbols

    def _alone(self, x: Tensor, index: int) -> Tensor:
        """Agent ``index``'s row ``(..., d)`` in an otherwise empty ``(..., A, d)``: each agent's
        networks read only its own row, so its outputs are those of the whole team's pass."""
        full = x.new_zeros(*x.shape[:-1], self.comm.topology.agents, x.shape[-1])
        full[..., index, :] = x
        return full

    def speak(self, obs: Tensor, index: Optional[int] = None) -> tuple[Tensor, Tensor]:
        """``(h, a)`` of observations ``(..., A, obs)``, or of agent ``index``'s own ``(..., obs)``."""
        if index is not None:
            h, a = self.speak(self._alone(obs, index))
            return h[..., index, :], a[..., index, :]
        h = torch.tanh(self.encoder(obs))
        return h, self.sender(h)

    def act(self, h: Tensor, received: Tensor, index: Optional[int] = None) -> Tensor:
        """Action logits of features ``(..., A, hidden)`` and received messages ``(..., A, k n)`` (of agent
        ``index`` alone, if given), the messages read by :attr:`receiver` (:mod:`dcomm.rl.receivers`)."""
        if index is not None:
            return self.act(self._alone(h, index), self._alone(received, index))[..., index, :]
        heard = self.comm.topology.heard().to(received.device)
        return self.action_head(torch.cat((h, self.receiver(h, received, heard)), -1))


def make_agents(obs_size: int, actions: int, agents: int, channel: Channel, cfg: MlpCommModelConfig,
                topology: Topology, share: bool, *, return_log_prob: bool = False,
                faults: Optional[FaultConfig] = None) -> tuple[ProbabilisticActor, MlpCommPolicy, TensorDictModule]:
    """The actor (a :class:`~torchrl.modules.ProbabilisticActor` whose log-probability includes the
    message's, for channels trained by policy gradient), its policy, and the centralised critic."""
    codec = Transceiver(channel, sender_gain=cfg.sender_gain, receiver_gain=cfg.receiver_gain,
                  receiver_offset=cfg.receiver_offset, logits="raw")
    comm = Communication(channel, cfg.message_size, topology, codec=codec, group=GROUP, faults=faults)
    policy = MlpCommPolicy(obs_size, actions, agents, comm, cfg.hidden, share, cfg.receiver)
    actor = ProbabilisticActor(policy, in_keys={"logits": LOGITS, "msg_log_prob": MSG_LOG_PROB}, out_keys=[ACTION],
                               distribution_class=MessageCategorical, return_log_prob=return_log_prob)
    critic = TensorDictModule(_mlp(obs_size, 1, agents, True, cfg.critic_hidden, depth=2, centralised=True),
                              in_keys=[OBS], out_keys=[VALUE])
    return actor, policy, critic


__all__ = ["MlpCommPolicy", "make_agents"]
