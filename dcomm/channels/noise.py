"""Shared dither: sender and receiver draw the same noise from a common seed, never sending it."""

from __future__ import annotations

import torch
from torch import Tensor

_MIX = 0x9E3779B97F4A7C15  # 64-bit golden-ratio constant, decorrelates (seed, step) pairs
_MASK = (1 << 63) - 1


class SharedNoise:
    """Deterministic ``U(-1/2, 1/2)`` noise keyed by ``(seed, step)``.

    Two instances built from the same ``seed`` return bit-identical tensors for the same
    ``step`` and shape, on any machine, so a receiver holding only the symbols ``k`` and the seed
    reconstructs the sender's ``zhat`` exactly. Multiply by the quantizer step ``d`` to get the
    dither ``eps ~ U(-d/2, d/2)``.

    Args:
        seed: the secret both ends share.
    """

    def __init__(self, seed: int) -> None:
        if not isinstance(seed, int) or seed < 0:
            raise ValueError(f"seed must be a non-negative int, got {seed!r}")
        self.seed = seed
        self.step = 0

    def key(self, step: int) -> int:
        return ((self.seed * _MIX) ^ (step + 1) * 0xBF58476D1CE4E5B9) & _MASK

    def draw(self, shape: tuple[int, ...] | torch.Size, step: int, device: torch.device | str = "cpu") -> Tensor:
        """Noise for message number ``step``: shape ``shape``, values in ``[-1/2, 1/2)``."""
        g = torch.Generator(device="cpu").manual_seed(self.key(step))
        return (torch.rand(tuple(shape), generator=g, dtype=torch.float64) - 0.5).to(
            device=device, dtype=torch.float32
        ).clamp_(-0.5, 0.5 - 2**-24)

    def next(self, shape: tuple[int, ...] | torch.Size, device: torch.device | str = "cpu") -> Tensor:
        """Noise for the next step of a stream; both ends advance in lockstep."""
        out = self.draw(shape, self.step, device)
        self.step += 1
        return out
