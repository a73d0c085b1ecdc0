"""Real-valued messages (32-bit floats) and the no-message lower bound."""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

from dcomm.channels.base import Channel, RealValued, Transmission
from dcomm.registry import CHANNELS

FLOAT_BITS = 32


@dataclass
class RealChannelConfig:
    """Schema of ``conf/channel/real.yaml``."""

    name: str = "real"


@dataclass
class NoneChannelConfig:
    """Schema of ``conf/channel/none.yaml``."""

    name: str = "none"


@CHANNELS.register("real", RealChannelConfig)
class RealChannel(RealValued, Channel):
    """Identity channel: the receiver gets the sender's float32 values, 32 bits per element.

    Shapes: ``u`` ``(..., n)`` -> ``value`` ``(..., n)``.
    """

    input_kind = "real"

    def forward(self, u: Tensor, eps: Tensor | None = None) -> Transmission:
        return Transmission(value=u)

    def payload_bits(self, t: Transmission) -> Tensor:
        return t.value.new_full(t.value.shape, float(FLOAT_BITS))

    def expected_bits(self, u: Tensor) -> Tensor:
        return u.new_full(u.shape, float(FLOAT_BITS))

    def label(self) -> str:
        return "real"


@CHANNELS.register("none", NoneChannelConfig)
class NoneChannel(Channel):
    """No communication: the receiver always gets zeros and nothing is sent (0 bits).

    Shapes: ``u`` ``(..., n)`` -> ``value`` ``(..., n)`` of zeros, no gradient to the sender.
    """

    input_kind = "real"
    differentiable = False
    framed_format = "nothing (0 bytes)"

    def forward(self, u: Tensor, eps: Tensor | None = None) -> Transmission:
        return Transmission(value=u.detach().new_zeros(u.shape))

    def transmit_rows(self, u: Tensor, rows: Tensor, eps: Tensor | None = None, *,
                      value_only: bool = False) -> Transmission:
        return Transmission(value=u.new_zeros((rows.numel(), *u.shape[1:])))

    def compress(self, sent: Tensor) -> bytes:
        return b""

    def decompress(self, data: bytes, count: int) -> Tensor:
        if data:
            raise ValueError(f"the none channel sends nothing, got {len(data)} bytes")
        return torch.zeros(count)

    def receive(self, sent: Tensor, noise: Tensor | None) -> Tensor:
        return torch.zeros_like(sent, dtype=torch.float32)

    def payload_bits(self, t: Transmission) -> Tensor:
        return t.value.new_zeros(t.value.shape)

    def expected_bits(self, u: Tensor) -> Tensor:
        return u.new_zeros(u.shape)

    def label(self) -> str:
        return "none"
