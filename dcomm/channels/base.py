"""The common interface of every channel: what a sender puts in, what a receiver gets out."""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import ClassVar, Literal

import torch
from torch import Tensor, nn

InputKind = Literal["real", "unit", "logit"]


@dataclass
class Transmission:
    """One use of a channel.

    Attributes:
        value: what the receiver reconstructs, shape ``(..., n)``.
        symbols: the integers actually sent (``int64``, ``(..., n)``), or ``None`` for a
            real-valued channel.
        eps: the shared dither used, in units of the step ``d`` (``(..., n)``), if any.
        log_prob: log-probability of the sampled symbols summed over the last dim (``(...,)``),
            for stochastic channels trained by policy gradient; ``None`` otherwise.
    """

    value: Tensor
    symbols: Tensor | None = None
    eps: Tensor | None = None
    log_prob: Tensor | None = None


class Channel(nn.Module, ABC):
    """Base class of all channels.

    A channel maps the sender's output ``u`` of shape ``(..., input_size(n))`` to a
    :class:`Transmission` whose ``value`` has shape ``(..., n)``. ``input_kind`` says what the
    sender must emit: ``"real"`` (any float), ``"unit"`` (in ``[0, 1]``, e.g. a sigmoid) or
    ``"logit"`` (raw logits the channel samples from).
    """

    input_kind: ClassVar[InputKind] = "real"
    #: True when gradients flow from ``value`` back to the sender's input.
    differentiable: ClassVar[bool] = True

    def input_size(self, n: int) -> int:
        """Number of sender outputs needed for an ``n``-element message."""
        return n

    @abstractmethod
    def forward(self, u: Tensor, eps: Tensor | None = None) -> Transmission:
        """Send ``u`` through the channel (``eps``: shared dither in units of the step)."""

    @abstractmethod
    def payload_bits(self, t: Transmission) -> Tensor:
        """Bits actually spent per element of ``t`` (the thesis's accounting), ``(..., n)``."""

    def expected_bits(self, u: Tensor) -> Tensor:
        """Exact expected payload bits per element for sender output ``u``, ``(..., n)``."""
        return self.payload_bits(self.forward(u))

    def message_shape(self, u: Tensor) -> torch.Size:
        """Shape ``(..., n)`` of the message carried for sender output ``u``."""
        return u.shape

    def penalty(self, u: Tensor) -> Tensor:
        """Differentiable per-element length penalty, ``(..., n)``; zero for fixed-length codes."""
        return u.new_zeros(self.message_shape(u))

    def extra_repr(self) -> str:
        return f"input_kind={self.input_kind!r}"


def check_unit_interval(z: Tensor, name: str = "z") -> None:
    """Raise ``ValueError`` unless every entry of ``z`` lies in ``[0, 1]``."""
    if not z.numel():
        return
    lo, hi = (float(v) for v in torch.aminmax(z.detach()))
    if not (lo >= 0.0 and hi <= 1.0):  # also catches NaN, which aminmax propagates
        raise ValueError(
            f"{name} must lie in [0, 1] (apply a sigmoid in the sender); got range [{lo:.4g}, {hi:.4g}]"
        )
