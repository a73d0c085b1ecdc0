"""RCL baseline: Bernoulli bits sampled from sigmoid logits, trained by policy gradient."""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor
from torch.distributions import Bernoulli

from dcomm.channels.base import Channel, Transmission


@dataclass
class BernoulliChannelConfig:
    """Schema of ``conf/channel/bernoulli.yaml``."""

    name: str
    bits: int

    def __post_init__(self) -> None:
        if self.bits < 1:
            raise ValueError(f"channel.bits must be an integer >= 1, got {self.bits}")


class BernoulliChannel(Channel):
    r"""Reinforced communication (RCL): each element is a bit :math:`b \sim \mathrm{Bernoulli}(\sigma(u))`.

    No gradient crosses the channel (``value`` is detached); the sender learns from
    ``log_prob`` (summed over the message) joined to the policy's log-probability. Pass the bits
    back as ``eps`` to re-evaluate the log-probability of stored samples.

    Args:
        bits: message length in bits (``n``); informational, the sender emits ``n`` logits.

    Shapes: ``u`` ``(..., n)`` logits -> ``value``/``symbols`` ``(..., n)``, ``log_prob`` ``(...)``.
    """

    input_kind = "logit"
    differentiable = False

    def __init__(self, bits: int = 40) -> None:
        super().__init__()
        if bits < 1:
            raise ValueError(f"bits must be >= 1, got {bits}")
        self.bits = bits

    @classmethod
    def from_config(cls, cfg: BernoulliChannelConfig) -> "BernoulliChannel":
        return cls(cfg.bits)

    def forward(self, u: Tensor, eps: Tensor | None = None) -> Transmission:
        dist = Bernoulli(logits=u)
        b = dist.sample() if eps is None else eps.to(u.dtype)
        return Transmission(value=b.detach(), symbols=b.long(), eps=b.detach(), log_prob=dist.log_prob(b).sum(-1))

    def payload_bits(self, t: Transmission) -> Tensor:
        return t.value.new_ones(t.value.shape)

    def expected_bits(self, u: Tensor) -> Tensor:
        return u.new_ones(u.shape)

    def extra_repr(self) -> str:
        return f"bits={self.bits}"
