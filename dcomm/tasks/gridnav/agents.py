"""Communicating agents for the grid-navigation task: a shared feed-forward actor and a central critic.

Both robots run the same :class:`CommPolicy` (shared parameters). For robot ``i`` the encoder reads
its ``(2, G, G)`` observation and emits features ``h_i`` and sender pre-activations ``a_i``; the
:class:`~dcomm.channels.transceiver.Transceiver` turns them into the channel's input (``sigmoid(sender_gain * a_i)`` for
``input_kind == "unit"``, the raw head for logit and real-valued channels). The channel turns it
into the message value ``m_i`` that robot ``1 - i`` receives (the :class:`~dcomm.rl.comm.Communication`
component, topology ``pairs``: encode, channel, decode, route), and the
action head maps ``[h_i, r(m_{1-i})]`` to 5 action logits, where
``r(m) = receiver_gain * (m - receiver_offset)`` for bounded channels and ``r(m) = m`` for
real-valued ones. Without that centring and gain (4 undoes ``sigmoid'(0) = 1/4``) the discrete
channel's messages start too faint to learn from. All robots act at once, so the message of step
``t`` is computed from the observation of step ``t`` and used in the same step (as in the thesis's
feed-forward set-up). With ``message_from="goal"`` the sender head reads a separate encoder of
plane 1 alone (the other robot's goal), so ``u_i`` cannot depend on robot ``i``'s own cell; the
action head still reads ``h_i`` from both planes.

The replay of the channel's noise and RCL's message log-probability: :mod:`dcomm.rl.policy`.
"""

from __future__ import annotations

from typing import Optional

import torch
from tensordict.nn import TensorDictModule
from torch import Tensor, nn
from torchrl.modules import ProbabilisticActor

from dcomm.channels import Channel
from dcomm.channels.transceiver import Transceiver
from dcomm.link.faults import FaultConfig
from dcomm.tasks.gridnav.config import MESSAGE_FROM, CommModelConfig  # noqa: F401  (re-exported)
from dcomm.tasks.gridnav.dynamics import NUM_ACTIONS
from dcomm.rl.comm import Communication, Topology
from dcomm.rl.keys import ACTION, GROUP, LOGITS, MESSAGE, MSG_LOG_PROB, OBS, VALUE
from dcomm.rl.policy import CommAgent, MessageCategorical


def message_length(channel: Channel, cfg: CommModelConfig) -> int:
    """Elements per message: the channel's own length if it imposes one (RCL's bits), else ``cfg.message_size``."""
    return int(channel.fixed_length or cfg.message_size)


def _conv_stack(c_in: int, c1: int, c2: int) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(c_in, c1, 3, padding=1), nn.ReLU(),
        nn.Conv2d(c1, c2, 3, padding=1), nn.ReLU(),
        nn.Flatten(),
    )


def _encoder(c_in: int, size: int, cfg: CommModelConfig) -> nn.Sequential:
    """``(B, c_in, G, G)`` planes -> ``(B, cfg.hidden)`` features: conv stack + fully connected."""
    return nn.Sequential(_conv_stack(c_in, cfg.conv1, cfg.conv2), nn.Linear(cfg.conv2 * size * size, cfg.hidden),
                         nn.ReLU())


class CommPolicy(CommAgent):
    """Encoder and sender head, the :class:`~dcomm.rl.comm.Communication` component, and the action
    head, shared by both robots.

    Reads ``("agents", "observation")`` ``(..., 2, 2, G, G)`` and, if present,
    ``("agents", "msg_noise")``; writes ``("agents", "message")`` (the sender head), then what :attr:`comm` writes (the received
    message, ``msg_log_prob``, ``msg_bits``, ``msg_noise``, ``msg_symbols``), and
    ``("agents", "logits")`` ``(..., 2, 5)``. :attr:`last_sender_input` and :attr:`last_symbols`
    are the component's (``u`` with its graph, for the length penalty; the symbols or ``None``).
    """

    def __init__(self, size: int, channel: Channel, cfg: CommModelConfig, faults: Optional[FaultConfig] = None) -> None:
        super().__init__()
        self.size = size
        codec = Transceiver(channel, sender_gain=cfg.sender_gain, receiver_gain=cfg.receiver_gain,
                      receiver_offset=cfg.receiver_offset, logits="raw")
        self.comm = Communication(channel, message_length(channel, cfg), Topology.pairs(2), codec=codec, group=GROUP,
                                  faults=faults)
        self.n = self.comm.n
        self.replays_noise = self.comm.replays_noise
        feat = cfg.hidden
        self.encoder = _encoder(2, size, cfg)
        # "goal": the sender reads only the other robot's goal plane through its own encoder, so a
        # message is a function of that goal (and the channel's noise), never of the sender's cell.
        self.goal_encoder = _encoder(1, size, cfg) if cfg.message_from == "goal" else None
        self.sender = nn.Linear(feat, self.comm.sender_width)
        self.action_head = nn.Sequential(nn.Linear(feat + self.comm.received_width, feat), nn.ReLU(),
                                         nn.Linear(feat, NUM_ACTIONS))
        self.in_keys = [OBS, *self.comm.in_keys[1:]]
        self.out_keys = [MESSAGE, *self.comm.out_keys, LOGITS]

    @property
    def channel(self) -> Channel:
        return self.comm.channel

    @property
    def codec(self) -> Transceiver:
        return self.comm.codec

    @property
    def last_sender_input(self) -> Tensor | None:
        return self.comm.last_sender_input

    @property
    def last_symbols(self) -> Tensor | None:
        return self.comm.last_symbols

    def sender_input(self, features: Tensor) -> Tensor:
        """``u``: the channel's input for the sender head's output (see :class:`~dcomm.channels.transceiver.Transceiver`)."""
        return self.codec.encode(self.sender(features))[0]

    def speak(self, obs: Tensor, index: Optional[int] = None) -> tuple[Tensor, Tensor]:
        """``(h, a)``: features ``(..., hidden)`` and message head ``(..., sender_width)`` of robots'
        observations ``(..., 2, G, G)`` (one robot's alone at execution, :mod:`dcomm.deploy`; the
        robots share their parameters, so ``index`` changes nothing)."""
        lead = obs.shape[:-3]
        g = self.size
        h = self.encoder(obs.reshape(-1, 2, g, g)).view(*lead, -1)
        speaker = h if self.goal_encoder is None else (  # plane 1 of a robot's observation is the other's goal
            self.goal_encoder(obs[..., 1:2, :, :].reshape(-1, 1, g, g)).view(*lead, -1))
        return h, self.sender(speaker)

    def act(self, h: Tensor, received: Tensor, index: Optional[int] = None) -> Tensor:
        """Action logits ``(..., 5)`` of features ``h`` and what the robot received ``(..., received_width)``."""
        return self.action_head(torch.cat((h, received), -1))


class Critic(nn.Module):
    """Central value of the full ``(4, G, G)`` state (conv stack + 2 fully connected layers).

    Output ``(..., 2, 1)``: the same team value for both agents (the reward is shared)."""

    def __init__(self, size: int, cfg: CommModelConfig) -> None:
        super().__init__()
        self.size = size
        self.net = nn.Sequential(
            _conv_stack(4, cfg.conv1, cfg.conv2),
            nn.Linear(cfg.conv2 * size * size, cfg.critic_hidden), nn.ReLU(),
            nn.Linear(cfg.critic_hidden, 1),
        )

    def forward(self, state: Tensor) -> Tensor:
        lead = state.shape[:-3]
        v = self.net(state.reshape(-1, 4, self.size, self.size)).view(*lead, 1, 1)
        return v.expand(*lead, 2, 1)


def make_agents(size: int, channel: Channel, cfg: CommModelConfig, *, return_log_prob: bool = False,
                faults: Optional[FaultConfig] = None) -> tuple[ProbabilisticActor, CommPolicy, TensorDictModule]:
    """The actor (a :class:`~torchrl.modules.ProbabilisticActor` over :class:`CommPolicy`), its
    communication module (its messages under ``faults`` in training), and the critic
    (``"state"`` -> ``("agents", "state_value")``)."""
    comm = CommPolicy(size, channel, cfg, faults)
    actor = ProbabilisticActor(
        comm,
        in_keys={"logits": LOGITS, "msg_log_prob": MSG_LOG_PROB},
        out_keys=[ACTION],
        distribution_class=MessageCategorical,
        return_log_prob=return_log_prob,
    )
    critic = TensorDictModule(Critic(size, cfg), in_keys=["state"], out_keys=[VALUE])
    return actor, comm, critic
