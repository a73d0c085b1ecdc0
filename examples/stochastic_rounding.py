"""A dcomm channel in one module, outside the package: stochastic rounding to M levels.

Load it with ``DCOMM_PLUGINS=stochastic_rounding`` (this folder on ``PYTHONPATH``), then
``dcomm channel=stochround channel.levels=4`` trains it on Cora, ``task=gridnav`` on the grid, and
``dcomm-report`` reports it; no other file is edited. The config's defaults are the option (no YAML).

The sender emits ``z`` in ``[0, 1]``; the symbol is ``k = floor(z (M-1) + r)`` with
``r ~ U(0, 1)`` drawn by the sender alone, so ``E[k / (M-1)] = z`` (unbiased), and the receiver
rebuilds ``k / (M-1)``. Unlike the dithered quantizer the error depends on ``z`` and the receiver
cannot subtract the noise. Straight-through: ``d value / d z = 1``.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

from dcomm.channels import SymbolChannel, Transmission, check_unit_interval, straight_through
from dcomm.registry import CHANNELS
from dcomm.validate import integer


@dataclass
class StochasticRoundingConfig:
    """``channel=stochround``: ``levels`` symbols per element."""

    name: str = "stochround"
    levels: int = 4

    def __post_init__(self) -> None:
        integer("channel.levels", self.levels, 2)


@CHANNELS.register("stochround", StochasticRoundingConfig)
class StochasticRounding(SymbolChannel):
    """Unbiased stochastic rounding of ``z`` in ``[0, 1]`` to ``levels`` values.

    Shapes: ``z`` ``(..., n)`` -> ``value``, ``symbols``, ``eps`` (the rounding draws) ``(..., n)``.
    """

    input_kind = "unit"

    def __init__(self, levels: int = 4) -> None:
        super().__init__()
        StochasticRoundingConfig(levels=levels)  # validates
        self.levels = levels

    def forward(self, u: Tensor, eps: Tensor | None = None) -> Transmission:
        check_unit_interval(u)
        r = torch.rand_like(u) if eps is None else eps
        k = torch.floor(u.detach() * (self.levels - 1) + r).clamp_(0, self.levels - 1)
        value = straight_through(u, k / (self.levels - 1))
        return Transmission(value=value, symbols=k.long(), eps=r)

    def label(self) -> str:
        return f"stochastic rounding M={self.levels}"
