r"""Priors that both ends of a channel share, to entropy-code its symbols (:mod:`dcomm.entropy`).

A prior is fitted, not stepped: after each training batch :meth:`Prior.update` moves it towards
the batch's statistics (an exponential moving average, ``decay``), which is the minimiser of the
rate term at the current messages. The sender is trained through :meth:`Prior.rate` against the
current prior (``loss.rate``); the prior never changes the model's gradients or randomness.

* :class:`SymbolPrior` (``model.prior=factorized``): one categorical over the ``M`` symbols per
  message element, for every channel that sends symbols.
* :class:`DitherPrior` (``model.prior=dithered``): a density of ``z`` per element; the
  probability of symbol ``k`` given the shared dither is the density's mass on the cell that
  decodes to ``k`` (universal quantization), so a constant element costs nothing wherever it
  sits. For subtractively dithered quantizers (:attr:`Channel.quantizer_step`).

Both are registered in :data:`PRIORS` under the names of ``model.prior``.
"""

from __future__ import annotations

import copy
import math
from abc import ABC, abstractmethod
from typing import TYPE_CHECKING, Optional

import torch
import torch.nn.functional as F
from torch import Tensor, nn

if TYPE_CHECKING:
    from dcomm.channels.base import Channel


class Prior(nn.Module, ABC):
    """The shared model of a message's symbols: rate (to train), update (to fit), tables (to code).

    Args:
        shape: the message's element shape (e.g. ``(heads, channels)`` or ``(n,)``).
        levels: ``M``, the channel's alphabet size.
        decay: the moving average's ``beta`` in ``[0, 1)`` (the first update replaces the start).
    """

    def __init__(self, shape: tuple[int, ...], levels: int, decay: float = 0.9) -> None:
        super().__init__()
        if not 0.0 <= decay < 1.0:
            raise ValueError(f"prior decay must lie in [0, 1), got {decay}")
        self.shape, self.levels, self.decay = tuple(shape), int(levels), float(decay)
        self.register_buffer("updates", torch.zeros((), dtype=torch.long))

    @abstractmethod
    def rate(self, channel: "Channel", u: Tensor, value: Tensor) -> Tensor:
        """Expected bits per element ``(..., *shape)`` of sending ``u`` (whose channel output was
        ``value``), differentiable in ``u`` (or ``value``, straight-through)."""

    @abstractmethod
    def update(self, channel: "Channel", u: Tensor) -> None:
        """Fit to the sender outputs ``u`` ``(..., *shape)`` of one batch."""

    @abstractmethod
    def tables(self, eps: Optional[Tensor]) -> Tensor:
        """Probabilities for the coder: ``(n, M)`` shared by all messages, or ``(count, n, M)`` given
        the dither ``eps`` ``(count, *shape)`` that sender and receiver share."""

    @property
    @abstractmethod
    def parameter_bits(self) -> int:
        """Bits to send the prior once (32-bit floats)."""

    def fitted(self, channel: "Channel", u: Tensor) -> "Prior":
        """A copy fitted at once to the sender outputs ``u`` (this prior is left as it is)."""
        new = copy.deepcopy(self)
        new.updates.zero_()
        new.update(channel, u)
        return new

    def _average(self, buf: Tensor, fit: Tensor) -> None:
        beta = self.decay if int(self.updates) else 0.0
        buf.mul_(beta).add_(fit.to(buf), alpha=1.0 - beta)
        self.updates += 1


class SymbolPrior(Prior):
    r"""A factorized categorical prior over the ``levels`` symbols of each element of a message.

    :meth:`update` moves the probabilities towards the batch's expected symbol frequencies
    (the channel's :meth:`~Channel.symbol_counts`, e.g. the two levels the dither picks between):

    .. math:: p_j \leftarrow \beta\, p_j + (1 - \beta)\, \frac{c_j + \alpha}{\sum_k c_{jk} + \alpha M}.

    Args:
        shape, levels, decay: see :class:`Prior`.
        smoothing: ``alpha > 0``, pseudo-counts that keep every symbol codable.

    Shapes: :attr:`probs` ``(*shape, M)``; :meth:`table` ``(n, M)`` with ``n = prod(shape)``.
    """

    probs: Tensor

    def __init__(self, shape: tuple[int, ...], levels: int, decay: float = 0.9, smoothing: float = 0.5) -> None:
        super().__init__(shape, levels, decay)
        if not smoothing > 0.0:
            raise ValueError(f"prior smoothing must be > 0, got {smoothing}")
        self.smoothing = float(smoothing)
        self.register_buffer("probs", torch.full((*self.shape, self.levels), 1.0 / self.levels))

    def log2p(self) -> Tensor:
        """``log2`` of the probabilities, ``(*shape, M)`` (a constant: no gradient reaches the prior)."""
        return torch.log2(self.probs)

    def table(self) -> Tensor:
        """The probabilities per element, flattened to ``(n, M)``."""
        return self.probs.reshape(-1, self.levels)

    def rate(self, channel: "Channel", u: Tensor, value: Tensor) -> Tensor:
        return channel.rate(u, self.log2p())

    @torch.no_grad()
    def update(self, channel: "Channel", u: Tensor) -> None:
        self.fit_counts(channel.symbol_counts(u, len(self.shape)))

    @torch.no_grad()
    def fit_counts(self, counts: Tensor) -> None:
        """Fit to expected symbol counts ``(*shape, M)`` of one batch."""
        fit = counts.to(self.probs) + self.smoothing
        self._average(self.probs, fit / fit.sum(-1, keepdim=True))

    def tables(self, eps: Optional[Tensor]) -> Tensor:
        return self.table()

    @property
    def parameter_bits(self) -> int:
        return 32 * (self.levels - 1) * math.prod(self.shape)

    def extra_repr(self) -> str:
        return f"shape={self.shape}, levels={self.levels}, decay={self.decay}, smoothing={self.smoothing}"


class DitherPrior(Prior):
    r"""A density of ``z`` in ``[0, 1]`` per element (a histogram of ``bins`` cells, piecewise-linear
    CDF :math:`F`), coding symbols conditioned on the shared dither.

    With the subtractively dithered quantizer of step ``d``, symbol ``k`` under dither ``eps`` is
    sent exactly when ``z`` lies in the cell :math:`[(k - \tfrac12 - \epsilon) d, (k + \tfrac12 - \epsilon) d]`,
    centred on the reconstruction :math:`\hat z = (k - \epsilon) d`, so

    .. math:: p(k \mid \epsilon) = F(\hat z + \tfrac d2) - F(\hat z - \tfrac d2),
        \qquad \text{rate} = -\log_2 p(k \mid \epsilon),

    which the straight-through :math:`\partial \hat z / \partial z = 1` makes differentiable in ``z``
    (as in learned compression with additive uniform noise). :meth:`update` moves the histogram
    towards the batch's histogram of ``z`` plus ``smoothing`` pseudo-counts per cell.

    Args:
        shape, levels, decay: see :class:`Prior`.
        step: the quantizer step ``d``.
        bins: histogram cells on ``[0, 1]``.
        smoothing: pseudo-counts per cell (``> 0``: every symbol stays codable).
    """

    density: Tensor

    def __init__(self, shape: tuple[int, ...], levels: int, step: float, decay: float = 0.9, bins: int = 256,
                 smoothing: float = 0.05) -> None:
        super().__init__(shape, levels, decay)
        if not step > 0 or bins < 2 or not smoothing > 0:
            raise ValueError(f"dither prior needs step > 0, bins >= 2 and smoothing > 0; got {step}, {bins}, {smoothing}")
        self.step, self.bins, self.smoothing = float(step), int(bins), float(smoothing)
        self.register_buffer("density", torch.full((*self.shape, self.bins), 1.0 / self.bins))  # mass per cell

    def cdf(self, x: Tensor) -> Tensor:
        """:math:`F(x)` for ``x`` ``(..., *shape)`` (clamped to ``[0, 1]``), differentiable in ``x``."""
        n = math.prod(self.shape)
        pos = x.clamp(0.0, 1.0) * self.bins
        cell = pos.detach().floor().clamp_(max=self.bins - 1).long()
        element = torch.arange(n, device=x.device).reshape(self.shape)
        mass = self.density.reshape(-1)
        edges = F.pad(self.density.reshape(n, self.bins).cumsum(-1), (1, 0)).reshape(-1)  # F at cell edges
        return edges[element * (self.bins + 1) + cell] + (pos - cell) * mass[element * self.bins + cell]

    def rate(self, channel: "Channel", u: Tensor, value: Tensor) -> Tensor:
        half = self.step / 2
        p = self.cdf(value + half) - self.cdf(value - half)
        return -torch.log2(p.clamp_min(1e-12))

    @torch.no_grad()
    def update(self, channel: "Channel", u: Tensor) -> None:
        z = u.detach().reshape(-1, math.prod(self.shape))
        cell = (z * self.bins).floor().clamp_(0, self.bins - 1).long()
        index = cell + torch.arange(z.shape[1], device=z.device) * self.bins
        counts = torch.bincount(index.reshape(-1), minlength=z.shape[1] * self.bins).to(self.density) + self.smoothing
        counts = counts.reshape(*self.shape, self.bins)
        self._average(self.density, counts / counts.sum(-1, keepdim=True))

    def tables(self, eps: Optional[Tensor]) -> Tensor:
        if eps is None:
            raise ValueError("the dither prior codes given the dither: pass the transmission's eps")
        count = eps.shape[0]
        k = torch.arange(self.levels, dtype=self.density.dtype, device=self.density.device)
        zhat = (k - eps.reshape(count, *self.shape, 1).to(self.density)) * self.step  # (count, *shape, M)
        half = self.step / 2
        flat = zhat.movedim(-1, 0)  # (M, count, *shape): cdf broadcasts over the leading dims
        p = (self.cdf(flat + half) - self.cdf(flat - half)).movedim(0, -1)
        return p.reshape(count, -1, self.levels).double()

    @property
    def parameter_bits(self) -> int:
        return 32 * (self.bins - 1) * math.prod(self.shape)

    def extra_repr(self) -> str:
        return (f"shape={self.shape}, levels={self.levels}, step={self.step:.4g}, bins={self.bins}, "
                f"decay={self.decay}, smoothing={self.smoothing}")


PRIOR_KINDS = ("factorized", "dithered")


def build_prior(kind: str, channel: "Channel", shape: tuple[int, ...], decay: float = 0.9) -> Optional[Prior]:
    """The prior ``kind`` (``model.prior``) for messages of ``shape`` on ``channel``; None for a
    channel that sends no symbols or does not model them (:attr:`Channel.models_symbols`).
    ``"dithered"`` needs a subtractively dithered quantizer."""
    if kind not in PRIOR_KINDS:
        raise ValueError(f"model.prior must be one of {', '.join(PRIOR_KINDS)}; got {kind!r}")
    levels = channel.alphabet_size
    if levels is None or not channel.models_symbols:
        return None
    if kind == "factorized":
        return SymbolPrior(shape, levels, decay=decay)
    step = channel.quantizer_step
    if step is None:
        raise ValueError(f"model.prior=dithered needs a dithered quantizer; channel {channel.label()!r} is not one "
                         f"(use model.prior=factorized)")
    return DitherPrior(shape, levels, step, decay=decay)


def fit_table(symbols: Tensor, levels: int, smoothing: float = 0.5) -> Tensor:
    """The table ``(n, levels)`` of a :class:`SymbolPrior` fitted at once to messages ``(count, n)``."""
    prior = SymbolPrior((symbols.shape[-1],), levels, decay=0.0, smoothing=smoothing)
    prior.fit_counts(F.one_hot(symbols.long(), levels).sum(0).double())
    return prior.table()
