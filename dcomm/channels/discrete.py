"""The dithered quantizer: M levels, exact uniform error, unit gradient."""

from __future__ import annotations

import contextlib
from dataclasses import dataclass
from typing import Any, Iterator, Literal, Optional

import torch
from torch import Tensor

from dcomm.channels.base import (SymbolChannel, Transmission, check_unit_interval, gather_straight_through,
                                 straight_through)
from dcomm.channels.noise import SharedNoise
from dcomm.bits.length_bound import expected_code_length, length_penalty
from dcomm.registry import CHANNELS
from dcomm.validate import integer, one_of

DitherMode = Literal["shared", "none"]
RangeRule = Literal["error", "clamp"]
REPLAY_STEP = 1 << 48  # shared-noise stream position of replay(seed): far beyond any training stream


@dataclass
class DiscreteChannelConfig:
    """Schema of ``conf/channel/discrete.yaml``; the one place its options are validated."""

    name: str = "discrete"
    levels: int = 16
    dither: str = "shared"
    out_of_range: str = "error"
    seed: Optional[int] = None

    def __post_init__(self) -> None:
        integer("channel.levels", self.levels, 2)
        one_of("channel.dither", self.dither, ("shared", "none"))
        one_of("channel.out_of_range", self.out_of_range, ("error", "clamp"))
        integer("channel.seed", self.seed, 0, null=True)


@CHANNELS.register("discrete", DiscreteChannelConfig)
class DiscreteChannel(SymbolChannel):
    r"""Subtractively dithered uniform quantizer with ``M`` levels on ``[0, 1]``.

    .. math::
        d = \frac{1}{M-1},\quad \epsilon \sim U(-\tfrac d2, \tfrac d2),\quad
        k = \operatorname{round}\!\left(\frac{z+\epsilon}{d}\right) \in \{0..M-1\},\quad
        \hat z = k d - \epsilon .

    Then :math:`\hat z = z + e` with :math:`e \sim U(-d/2, d/2)` independent of ``z``, and the
    forward pass is straight-through, so :math:`\partial \hat z / \partial z = 1` exactly. The
    symbol ``k`` is what goes on the wire; ``eps`` is never sent: both ends draw it from a
    :class:`~dcomm.channels.noise.SharedNoise` with the same seed, or the caller passes it.

    Args:
        levels: ``M >= 2``.
        dither: ``"shared"`` (subtractive dither, the default) or ``"none"`` (plain rounding,
            ``eps = 0``; the error is then deterministic and not uniform).
        out_of_range: ``"error"`` raises ``ValueError`` for ``z`` outside ``[0, 1]``;
            ``"clamp"`` clamps ``z`` to ``[0, 1]`` first (the gradient still passes as 1).
        noise: shared noise source; without one, eps is drawn from torch's global generator.

    Shapes: ``z`` ``(..., n)`` -> ``value``, ``symbols``, ``eps`` ``(..., n)``.
    """

    input_kind = "unit"

    def __init__(
        self,
        levels: int = 16,
        dither: DitherMode = "shared",
        out_of_range: RangeRule = "error",
        noise: SharedNoise | None = None,
    ) -> None:
        super().__init__()
        DiscreteChannelConfig(levels=levels, dither=dither, out_of_range=out_of_range)  # validates
        self.levels = levels
        self.dither = dither
        self.out_of_range = out_of_range
        self.noise = noise

    @property
    def step(self) -> float:
        """Quantizer step ``d = 1 / (M - 1)``."""
        return 1.0 / (self.levels - 1)

    @property
    def quantizer_step(self) -> Optional[float]:
        return self.step if self.dither == "shared" else None

    @classmethod
    def from_config(cls, cfg: DiscreteChannelConfig) -> "DiscreteChannel":
        noise = SharedNoise(cfg.seed) if cfg.seed is not None else None
        return cls(cfg.levels, cfg.dither, cfg.out_of_range, noise)  # type: ignore[arg-type]

    # -- the two ends ---------------------------------------------------------------------
    def shared_noise(self, shape: torch.Size, device: torch.device) -> Tensor:
        """Dither for one use, in units of ``d`` (``U(-1/2, 1/2)``), or zeros without dither."""
        if self.dither == "none":
            return torch.zeros(shape, device=device)
        if self.noise is not None:
            return self.noise.next(shape, device)
        return torch.empty(shape, device=device).uniform_(-0.5, 0.5)  # bit for bit torch.rand(shape) - 0.5

    def _check(self, z: Tensor) -> Tensor:
        if self.out_of_range == "clamp":
            return z.clamp(0.0, 1.0)
        check_unit_interval(z)
        return z

    def _round(self, z: Tensor, eps: Tensor) -> Tensor:
        return self._round_scaled(z.detach() * (self.levels - 1), eps)

    def _round_scaled(self, scaled: Tensor, eps: Tensor) -> Tensor:
        """``round(z (M - 1) + eps)`` in ``0..M-1``, in the memory of ``scaled`` (``z (M - 1)``, a tensor of its own)."""
        # float32 (cheaper than float64); may differ from exact rounding only within one ulp
        # of a cell edge, a set of measure zero, and sender and receiver share this code.
        return scaled.add_(eps).round_().clamp_(0, self.levels - 1)

    def _reconstruct(self, k: Tensor, eps: Tensor, reuse: bool = False) -> Tensor:
        """``(k - eps) / (M - 1)``; ``reuse``: in the memory of ``k`` (float symbols, gone afterwards)."""
        return (k.sub_(eps) if reuse else k.to(eps.dtype) - eps).div_(self.levels - 1)

    def encode(self, z: Tensor, eps: Tensor) -> Tensor:
        """Sender: ``k = round((z + eps d) / d)``, int64 in ``0..M-1`` (``eps`` in units of d)."""
        return self._round(self._check(z), eps).long()

    def decode(self, k: Tensor, eps: Tensor) -> Tensor:
        """Receiver: ``zhat = k d - eps d`` (``eps`` in units of d)."""
        if k.dtype not in (torch.int64, torch.int32) or (k.numel() and (k.min() < 0 or k.max() >= self.levels)):
            raise ValueError(f"symbols must be integers in 0..{self.levels - 1}")
        return self._reconstruct(k, eps)

    def link_noise(self, shape: torch.Size | tuple[int, ...], noise: SharedNoise, index: int) -> Tensor:
        """The link's dither for message ``index`` (zeros without dither)."""
        return torch.zeros(tuple(shape)) if self.dither == "none" else noise.draw(shape, index)

    def receive(self, sent: Tensor, noise: Optional[Tensor]) -> Tensor:
        """:meth:`decode` (``noise``: the dither; None reads as no dither)."""
        return self.decode(sent, torch.zeros(sent.shape) if noise is None else noise)

    def forward(self, u: Tensor, eps: Tensor | None = None) -> Transmission:
        z = self._check(u)
        if eps is None:
            eps = self.shared_noise(z.shape, z.device)
        k = self._round(z, eps)
        # Straight-through: the value is bit for bit the receiver's decode(k, eps), and
        # d value / d u = 1, also where "clamp" moved u (an infinite u stays finite).
        value = straight_through(u, self._reconstruct(k, eps))
        return Transmission(value=value, symbol_values=k, eps=eps)

    def transmit_rows(self, u: Tensor, rows: Tensor, eps: Tensor | None = None, *,
                      value_only: bool = False) -> Transmission:
        """Checks (or clamps) and scales each sender's ``u`` once, then quantizes every row it is sent on;
        bit for bit :meth:`forward` of ``u[rows]``, the gradient summed per sender (``value_only``: the
        value is rebuilt in the symbols' memory)."""
        scaled = self._check(u).detach() * (self.levels - 1)
        if eps is None:
            eps = self.shared_noise(torch.Size((rows.numel(), *u.shape[1:])), u.device)
        k = self._round_scaled(scaled.index_select(0, rows), eps)
        value = gather_straight_through(u, rows, self._reconstruct(k, eps, reuse=value_only))
        return Transmission(value=value) if value_only else Transmission(value=value, symbol_values=k, eps=eps)

    # -- wire and accounting ----------------------------------------------------------------
    def expected_bits(self, u: Tensor) -> Tensor:
        return expected_code_length(self._check(u), self.levels, dithered=self.dither == "shared")

    def penalty(self, u: Tensor) -> Tensor:
        return length_penalty(u, self.levels)

    def _neighbours(self, u: Tensor) -> tuple[Tensor, Tensor]:
        """``(j, t)``: the dither sends level ``j + 1`` with probability ``t``, else ``j``."""
        y = self._check(u) * (self.levels - 1)
        j = torch.floor(y.detach()).clamp_(0, self.levels - 2)
        t = y - j
        if self.dither == "none":  # plain rounding: deterministic (and no gradient)
            t = (t.detach() >= 0.5).to(y.dtype)
        return j.long(), t

    def symbol_probs(self, u: Tensor) -> Tensor:
        j, t = self._neighbours(u)
        probs = torch.zeros(*t.shape, self.levels, dtype=t.dtype, device=t.device)
        return probs.scatter(-1, j.unsqueeze(-1), (1 - t).unsqueeze(-1)).scatter_add(
            -1, (j + 1).unsqueeze(-1), t.unsqueeze(-1))

    def rate(self, u: Tensor, log2p: Tensor) -> Tensor:
        r"""Piecewise linear in ``z``: :math:`-(1-t)\log_2 p(j) - t \log_2 p(j+1)` with
        :math:`z (M-1) = j + t` (the dither picks level ``j + 1`` with probability ``t``)."""
        j, t = self._neighbours(u)
        lp = log2p.expand(*t.shape, self.levels)
        lo = lp.gather(-1, j.unsqueeze(-1)).squeeze(-1)
        hi = lp.gather(-1, (j + 1).unsqueeze(-1)).squeeze(-1)
        return -(lo + t * (hi - lo))

    def symbol_counts(self, u: Tensor, element_ndim: int, weight: Optional[Tensor] = None) -> Tensor:
        with torch.no_grad():
            j, t = self._neighbours(u.detach())
            shape = t.shape[t.dim() - element_ndim:]
            cell = torch.arange(shape.numel(), device=t.device).reshape(shape) * self.levels + j
            size = shape.numel() * self.levels
            lo, hi = 1 - t, t
            if weight is not None:
                w = weight.to(t).reshape(*weight.shape, *[1] * element_ndim)
                lo, hi = lo * w, hi * w
            counts = (torch.bincount(cell.reshape(-1), lo.reshape(-1), size)
                      + torch.bincount((cell + 1).reshape(-1), hi.reshape(-1), size))
            return counts.reshape(*shape, self.levels)

    # -- state ----------------------------------------------------------------------------
    def get_state(self) -> dict[str, Any]:
        return {} if self.noise is None else {"noise_step": self.noise.step}

    def set_state(self, state: dict[str, Any]) -> None:
        if set(state) != set(self.get_state()):
            raise ValueError(f"channel state has keys {sorted(state)}, this channel {sorted(self.get_state())}")
        if self.noise is not None:
            self.noise.step = int(state["noise_step"])

    @contextlib.contextmanager
    def replay(self, seed: int) -> Iterator[None]:
        """Also rewinds the shared-noise stream to a fixed position for ``seed`` (restored on exit),
        so two evaluations in a row see the same dither, sender and receiver alike."""
        with super().replay(seed):
            if self.noise is None:
                yield
                return
            saved, self.noise.step = self.noise.step, REPLAY_STEP + seed
            try:
                yield
            finally:
                self.noise.step = saved

    def label(self) -> str:
        return f"M={self.levels}"

    def extra_repr(self) -> str:
        return f"levels={self.levels}, dither={self.dither!r}, out_of_range={self.out_of_range!r}"
