"""Gumbel-softmax straight-through channel over M categories per element (a biased estimator)."""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import Tensor

from dcomm.channels.base import SymbolChannel, Transmission, straight_through
from dcomm.bits.symbol_code import code_length
from dcomm.registry import CHANNELS
from dcomm.validate import integer, number


@dataclass
class GumbelChannelConfig:
    """Schema of ``conf/channel/gumbel.yaml``; the one place its options are validated."""

    name: str = "gumbel"
    levels: int = 16
    temperature: float = 1.0

    def __post_init__(self) -> None:
        integer("channel.levels", self.levels, 2)
        number("channel.temperature", self.temperature, 0, low_open=True)


@CHANNELS.register("gumbel", GumbelChannelConfig)
class GumbelChannel(SymbolChannel):
    r"""Straight-through Gumbel-softmax over ``M`` categories per element.

    The sender emits ``M`` logits per element; the channel draws
    :math:`k = \arg\max_j (\ell_j + g_j)`, :math:`g \sim \mathrm{Gumbel}(0, 1)`, sends ``k`` with
    the variable-length code, and the receiver gets the level value :math:`k / (M-1)`. The
    backward pass uses the relaxed sample :math:`\mathrm{softmax}((\ell + g)/\tau)` (biased).
    ``eps`` (optional) is the Gumbel noise ``g`` of shape ``(..., n, M)``, for replay.

    Args:
        levels: ``M >= 2`` categories.
        temperature: ``tau > 0`` of the relaxation.

    Shapes: ``u`` ``(..., n * M)`` -> ``value``/``symbols`` ``(..., n)``, ``eps`` ``(..., n, M)``.
    """

    input_kind = "logit"

    def __init__(self, levels: int = 16, temperature: float = 1.0) -> None:
        super().__init__()
        GumbelChannelConfig(levels=levels, temperature=temperature)  # validates
        self.levels = levels
        self.temperature = temperature
        self.register_buffer("grid", torch.linspace(0.0, 1.0, levels), persistent=False)

    def input_size(self, n: int) -> int:
        return n * self.levels

    def unit_to_input(self, z: Tensor) -> Tensor:
        """Logits ``-((z - l) / d)^2 / 2`` over the levels ``l``, peaked at the level nearest ``z``."""
        logits = -0.5 * ((z.unsqueeze(-1) - self.grid) * (self.levels - 1)) ** 2
        return logits.flatten(-2)

    def message_shape(self, u: Tensor) -> torch.Size:
        return u.shape[:-1] + (u.shape[-1] // self.levels,)

    def _logits(self, u: Tensor) -> Tensor:
        if u.shape[-1] % self.levels:
            raise ValueError(f"last dim {u.shape[-1]} is not a multiple of levels {self.levels}")
        return u.view(self.message_shape(u) + (self.levels,))

    def forward(self, u: Tensor, eps: Tensor | None = None) -> Transmission:
        logits = self._logits(u)
        if eps is None:
            eps = -torch.log(-torch.log(torch.rand_like(logits).clamp_(1e-20, 1.0 - 1e-7)))
        soft = F.softmax((logits + eps) / self.temperature, dim=-1)
        k = soft.argmax(-1)
        # Straight-through, exactly: the value is the level k / (M - 1) bit for bit (no real-valued
        # side channel through soft - soft.detach()), the gradient that of the relaxed value.
        value = straight_through((soft * self.grid).sum(-1), self.grid[k])
        return Transmission(value=value, symbols=k, eps=eps)

    def receive(self, sent: Tensor, noise: Tensor | None) -> Tensor:
        """The level of each symbol, ``k / (M - 1)``."""
        return self.grid[sent]

    def label(self) -> str:
        return f"Gumbel M={self.levels}"

    def _costs(self) -> Tensor:
        return code_length(torch.arange(1, self.levels + 1)).float().to(self.grid.device)

    def expected_bits(self, u: Tensor) -> Tensor:
        return (F.softmax(self._logits(u.detach()), -1) * self._costs()).sum(-1)

    def symbol_probs(self, u: Tensor) -> Tensor:
        """The Gumbel-max sample is distributed as ``softmax(logits)`` (at any temperature)."""
        return F.softmax(self._logits(u), -1)

    def penalty(self, u: Tensor) -> Tensor:
        """Exact, differentiable expected code length under the sampling distribution."""
        return (F.softmax(self._logits(u), -1) * self._costs()).sum(-1)

    def extra_repr(self) -> str:
        return f"levels={self.levels}, temperature={self.temperature}"
