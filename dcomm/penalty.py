"""Length penalty (thesis eq. 8), the exact expected code length under the dither, and the ``loss`` group."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

import torch
from torch import Tensor

from dcomm.registry import register_config


def length_penalty(z: Tensor, levels: int) -> Tensor:
    r"""Per-element bound :math:`\log_2(M z + 1)` on the expected payload bits, ``(..., n)``.

    Differentiable in ``z``; average it over edges, steps and elements and weight by
    ``loss.lam``. It upper-bounds :func:`expected_code_length` for every ``z`` in ``[0, 1]``.
    """
    return torch.log2(levels * z + 1.0)


def _floor_log2(m: Tensor) -> Tensor:
    return torch.floor(torch.log2(m))


def expected_code_length(z: Tensor, levels: int, dithered: bool = True) -> Tensor:
    r"""Exact expected payload bits per element of the dithered quantizer.

    With :math:`z/d = n + f` (:math:`0 \le f < 1`), the symbol is :math:`k = n` with probability
    :math:`1-f` and :math:`n + 1` with probability :math:`f`; the cost of :math:`k` is
    :math:`\lfloor \log_2(k+1) \rfloor`. Without dither :math:`k = \mathrm{round}(z/d)`.
    Not differentiable (piecewise linear in ``z``); use :func:`length_penalty` to train.
    """
    y = z.detach().double() * (levels - 1)
    if not dithered:
        return _floor_log2(torch.round(y) + 1).float()
    n = torch.floor(y).clamp(max=levels - 1)
    f = y - n
    lo = _floor_log2(n + 1)
    hi = _floor_log2((n + 2).clamp(max=levels))
    return ((1 - f) * lo + f * hi).float()


def max_code_length(levels: int) -> int:
    """Longest codeword for ``levels`` symbols: ``floor(log2 M)``."""
    return int(math.floor(math.log2(levels)))


@register_config("loss", "length")
@dataclass
class LengthLossConfig:
    """Schema of ``conf/loss/length.yaml``:
    ``task loss + s(progress) * (lam * mean length penalty + rate * mean rate)``, where the rate is
    the expected entropy-coded bits per element under the learned prior (:meth:`Channel.rate`) and
    ``s`` the schedule (0 for ``delay``, then a linear ramp to 1 over ``ramp``)."""

    name: str
    lam: float
    delay: int
    ramp: int
    rate: float = 0.0

    def __post_init__(self) -> None:
        for key in ("lam", "rate"):
            value = getattr(self, key)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not value >= 0:
                raise ValueError(f"loss.{key} must be a float >= 0, got {value!r}")
        for key in ("delay", "ramp"):
            value = getattr(self, key)
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                raise ValueError(f"loss.{key} must be an integer >= 0, got {value!r}")

    @staticmethod
    def irrelevant_keys(values: Mapping[str, Any]) -> set[str]:
        """At ``lam = rate = 0`` the schedule changes nothing, and ``rate = 0`` is training without the
        rate term, as before it existed (see :func:`dcomm.config.effective_config`)."""
        rate = set() if values.get("rate") else {"rate"}
        return rate if values.get("lam") or values.get("rate") else rate | {"delay", "ramp"}

    def weight(self, progress: int) -> float:
        """Penalty weight after ``progress`` epochs (Cora) or env steps (RL): 0 for ``delay``,
        then linear up to ``lam`` over ``ramp``."""
        return self._scheduled(self.lam, progress)

    def rate_weight(self, progress: int) -> float:
        """The rate term's weight on the same schedule, up to ``rate``."""
        return self._scheduled(self.rate, progress)

    def full(self, progress: int) -> bool:
        """Whether both weights have reached their final values (always, when both are 0)."""
        return self.weight(progress) >= self.lam and self.rate_weight(progress) >= self.rate

    def _scheduled(self, value: float, progress: int) -> float:
        if progress < self.delay:
            return 0.0
        if self.ramp == 0:
            return value
        return value * min(1.0, (progress - self.delay) / self.ramp)
