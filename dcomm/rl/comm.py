r"""A TorchRL communication component: each agent's message crosses a dcomm channel to its receivers.

A policy writes a message head ``a`` per agent to ``(group, "message")`` ``(..., A, width)``;
:class:`Communication` turns it into the channel's input with its :class:`~dcomm.channels.transceiver.Transceiver`
(``u = encode(a)``), sends it through any registered channel, decodes what arrives and routes it by
a :class:`Topology`, so that receiver ``i`` reads

.. math::
    r_i = \big[\, \mathrm{decode}(\hat m_{s_{i,1}}),\ \dots,\ \mathrm{decode}(\hat m_{s_{i,k}}) \,\big]
    \in \mathbb{R}^{k n}

at ``(group, "received")``, where ``s_i`` are the ``k`` agents it hears (a missing sender, ``-1``,
reads as zeros). Everything the loss needs to replay the same reconstruction is written to the
rollout: the channel's randomness (dither, sampled bits, Gumbel noise) at ``(group, "msg_noise")``,
the symbols at ``(group, "msg_symbols")``, the message log-probability (channels trained by policy
gradient) at ``(group, "msg_log_prob")`` and the payload bits of each message at
``(group, "msg_bits")``. When ``msg_noise`` is present the channel replays it, so an actor run
again inside a TorchRL loss (A2C, PPO) rebuilds the received values bit for bit.

Example::

    >>> comm = Communication(channel, n=10, topology=Topology.pairs(2))
    >>> td = TensorDict({("agents", "message"): torch.randn(8, 2, comm.sender_width)}, [8])
    >>> comm(td)["agents", "received"].shape
    torch.Size([8, 2, 10])
"""

from __future__ import annotations

from typing import Optional

import torch
from tensordict import NestedKey, TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torch import Tensor

from dcomm.channels import Channel
from dcomm.channels.transceiver import Transceiver
from dcomm.link.faults import FaultConfig, LinkFaults, torch_uniform
from dcomm.link.frames import arrives
from dcomm.rl.keys import REPLAYED, TOPOLOGIES, group_keys
from dcomm.rl.topology import Nearest, Topology



class Communication(TensorDictModuleBase):
    """Carries every agent's message through ``channel`` to the receivers of ``topology``.

    Args:
        channel: any registered dcomm channel.
        n: message elements per agent (a channel that imposes its own length overrides it).
        topology: who hears whom.
        codec: the sender and receiver ends (default: ``Transceiver(channel)``).
        group: the TensorDict group the keys live in.

    Reads ``(group, "message")`` ``(..., A, sender_width)``, when present ``(group, "msg_noise")``, and with a
    topology by position (:class:`~dcomm.rl.topology.Nearest`) the agents' ``(group, "position")``
    ``(..., A, d)``; writes ``(group, "received")`` ``(..., A, received_width)``,
    ``msg_log_prob`` and ``msg_bits`` ``(..., A)``, ``msg_noise`` (channels that draw noise) and
    ``msg_symbols`` ``(..., A, n)`` (channels that send symbols). After a forward,
    :attr:`last_sender_input` holds ``u`` with its graph (for the length penalty
    ``channel.penalty(u)``) and :attr:`last_symbols` the symbols (``None`` for real values).
    """

    def __init__(self, channel: Channel, n: int, topology: Topology, *, codec: Optional[Transceiver] = None,
                 group: str = "agents", faults: Optional[FaultConfig] = None) -> None:
        super().__init__()
        self.codec = codec if codec is not None else Transceiver(channel)
        self.topology = topology
        self.n = int(channel.fixed_length or n)
        self.keys = group_keys(group)
        self.replays_noise = channel.input_kind != "real"  # bounded channels draw noise (dither, samples)
        self.sends_symbols = channel.alphabet_size is not None
        if faults is not None and faults.delay:
            raise ValueError("faults.delay applies at execution only (dcomm-eval, dcomm-deploy), not in training")
        self.faults = faults if faults is not None and faults.active else None
        if self.faults is not None and topology.dynamic:
            raise ValueError("faults in training need a fixed topology; model.topology=knearest changes who hears "
                             "whom every step")
        k = self.keys
        replayed = ([k["msg_noise"]] if self.replays_noise else []) + ([k["msg_intact"]] if self.faults else [])
        self.in_keys = [k["message"]] + replayed + ([k["position"]] if topology.dynamic else [])
        self.out_keys = ([k["received"], k["msg_log_prob"], k["msg_bits"]] + replayed
                         + ([k["msg_symbols"]] if self.sends_symbols else []))
        self.last_sender_input: Optional[Tensor] = None
        self.last_symbols: Optional[Tensor] = None

    @property
    def channel(self) -> Channel:
        return self.codec.channel

    @property
    def sender_width(self) -> int:
        """Width of the message head a policy must write."""
        return self.codec.sender_width(self.n)

    @property
    def received_width(self) -> int:
        """Width of what each receiver reads."""
        return self.topology.fan_in * self.n

    def intact(self, sent: Tensor) -> Tensor:
        """Which messages reach their receivers: ``(..., A, k)`` bool, for ``sent`` ``(..., A, n)``.

        Each message is packed into its frame (:func:`dcomm.link.frames.pack_many`) and every link's copy
        goes through :attr:`faults` with torch's generator as the source of randomness (so a
        checkpoint keeps it). A frame that arrives unchanged is intact; any other is erased, and its
        receiver reads zeros. (At execution a frame whose corruption the CRC-16 misses is read as
        it arrives; training reads it as erased.) Missing senders count as intact.
        """
        assert self.faults is not None
        lead, agents = sent.shape[:-2], self.topology.agents
        flat = sent.detach().reshape(-1, agents, sent.shape[-1])
        faults = LinkFaults(self.faults, uniform=torch_uniform)
        out = torch.ones(flat.shape[0], agents, self.topology.fan_in, dtype=torch.bool)
        for i, heard in enumerate(self.topology.senders.tolist()):
            for j, s in enumerate(heard):
                if s >= 0:
                    out[:, i, j] = arrives(self.channel, flat[:, s], faults)
        return out.reshape(*lead, agents, self.topology.fan_in).to(sent.device)

    def key(self, name: str) -> NestedKey:
        """The nested key of ``name`` (see :func:`group_keys`)."""
        return self.keys[name]

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        k, channel = self.keys, self.channel
        a = tensordict.get(k["message"])
        u = self.codec.encode(a)[0]
        noise = tensordict.get(k["msg_noise"], None) if self.replays_noise else None
        t = channel(u, eps=noise)
        positions = tensordict.get(k["position"]) if self.topology.dynamic else None
        received = self.topology.route(self.codec.decode(t.value), positions)
        if self.faults is not None:
            intact = tensordict.get(k["msg_intact"], None)
            if intact is None:
                intact = self.intact(t.sent)
            tensordict.set(k["msg_intact"], intact)
            received = received * intact.repeat_interleave(self.n, -1).to(received.dtype)
        tensordict.set(k["received"], received)
        log_prob = t.log_prob if t.log_prob is not None else a.new_zeros(a.shape[:-1])
        with torch.no_grad():
            bits = channel.payload_bits(t).sum(-1)
        tensordict.set(k["msg_log_prob"], log_prob)
        tensordict.set(k["msg_bits"], bits)
        if self.replays_noise:
            if t.eps is None:
                raise RuntimeError(f"channel {channel.label()!r} returned no eps to replay")
            tensordict.set(k["msg_noise"], t.eps.detach())
        self.last_sender_input = u
        self.last_symbols = None if t.symbols is None else t.symbols.detach()
        if self.last_symbols is not None:
            tensordict.set(k["msg_symbols"], self.last_symbols)
        return tensordict


__all__ = ["REPLAYED", "TOPOLOGIES", "Communication", "Nearest", "Topology", "group_keys"]
