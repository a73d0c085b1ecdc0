"""RCL baseline: Bernoulli bits sampled from sigmoid logits, trained by policy gradient."""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor
from torch.distributions import Bernoulli

from dcomm.channels.base import SymbolChannel, Transmission
from dcomm.registry import CHANNELS
from dcomm.validate import integer


@dataclass
class BernoulliChannelConfig:
    """Schema of ``conf/channel/bernoulli.yaml``; the one place its options are validated."""

    name: str = "bernoulli"
    bits: int = 40

    def __post_init__(self) -> None:
        integer("channel.bits", self.bits, 1)


@CHANNELS.register("bernoulli", BernoulliChannelConfig)
class BernoulliChannel(SymbolChannel):
    r"""Reinforced communication (RCL): each element is a bit :math:`b \sim \mathrm{Bernoulli}(\sigma(u))`.

    No gradient crosses the channel (``value`` is detached); the sender learns from
    ``log_prob`` (summed over the message) joined to the policy's log-probability. Pass the bits
    back as ``eps`` to re-evaluate the log-probability of stored samples.

    Args:
        bits: message length in bits (``n``), imposed on the model (:attr:`fixed_length`).

    Shapes: ``u`` ``(..., n)`` logits -> ``value``/``symbols`` ``(..., n)``, ``log_prob`` ``(...)``.
    """

    input_kind = "logit"
    differentiable = False

    def __init__(self, bits: int = 40) -> None:
        super().__init__()
        BernoulliChannelConfig(bits=bits)  # validates
        self.bits = bits
        self.levels = 2  # symbols 0 and 1 (on the wire: the Elias-gamma stream of SymbolChannel)

    @property
    def fixed_length(self) -> int:
        return self.bits

    def forward(self, u: Tensor, eps: Tensor | None = None) -> Transmission:
        dist = Bernoulli(logits=u)
        b = dist.sample() if eps is None else eps.to(u.dtype)
        return Transmission(value=b.detach(), symbols=b.long(), eps=b.detach(), log_prob=dist.log_prob(b).sum(-1))

    def payload_bits(self, t: Transmission) -> Tensor:
        return t.value.new_ones(t.value.shape)

    def expected_bits(self, u: Tensor) -> Tensor:
        return u.new_ones(u.shape)

    def symbol_probs(self, u: Tensor) -> Tensor:
        p = torch.sigmoid(u)
        return torch.stack((1 - p, p), -1)

    def label(self) -> str:
        return f"RCL {self.bits} bits"

    def extra_repr(self) -> str:
        return f"bits={self.bits}"
