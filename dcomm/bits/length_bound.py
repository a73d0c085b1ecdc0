"""The length bound: the thesis's length penalty (eq. 8) and the exact expected code length under the dither."""

from __future__ import annotations

import math
import torch
from torch import Tensor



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


__all__ = ["expected_code_length", "length_penalty", "max_code_length"]
