r"""Priors that both ends of a channel share, to entropy-code its symbols (:mod:`dcomm.bits.ans`).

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
* :class:`SideDitherPrior` (``model.prior=side``): the dithered prior with one density per
  *context*, the receiver's own sender output for the same element bucketed into ``C`` cells: side
  information the decoder holds without it being sent (its own projection), which neighbours in a
  homophilous graph share.

They are listed in :data:`PRIOR_KINDS` under the names of ``model.prior``. Every method takes an
optional ``context`` (the receiver's own ``z``, shaped like the messages); priors without contexts ignore it.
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

    #: whether :meth:`rate`, :meth:`update` and :meth:`tables` need the receiver's ``context``
    needs_context = False
    #: whether :meth:`rate` reads each message's channel output ``value`` (then it is computed per
    #: message), or only the sender output ``u`` (then once per sender, counted per message it sends)
    reads_value = False

    @abstractmethod
    def rate(self, channel: "Channel", u: Optional[Tensor], value: Optional[Tensor],
             context: Optional[Tensor] = None) -> Tensor:
        """Expected bits per element ``(..., *shape)`` of sending ``u`` (whose channel output was
        ``value``), differentiable in ``u`` (or ``value``, straight-through). A prior reads one of the
        two (:attr:`reads_value`); the other may be None."""

    @abstractmethod
    def update(self, channel: "Channel", u: Tensor, context: Optional[Tensor] = None,
               weight: Optional[Tensor] = None) -> None:
        """Fit to the sender outputs ``u`` ``(..., *shape)`` of one batch; ``weight`` (``u``'s leading
        shape) counts each one that many times (a sender's links)."""

    @abstractmethod
    def tables(self, eps: Optional[Tensor], context: Optional[Tensor] = None) -> Tensor:
        """Probabilities for the coder: ``(n, M)`` shared by all messages, or ``(count, n, M)`` given
        the dither ``eps`` ``(count, *shape)`` that sender and receiver share (and the receivers'
        ``context``, ``(count, *shape)``, for a prior that :attr:`needs_context`)."""

    @property
    @abstractmethod
    def parameter_bits(self) -> int:
        """Bits to send the prior once (32-bit floats)."""

    def fitted(self, channel: "Channel", u: Tensor, context: Optional[Tensor] = None) -> "Prior":
        """A copy fitted at once to the sender outputs ``u`` (this prior is left as it is)."""
        new = copy.deepcopy(self)
        new.updates.zero_()
        new.update(channel, u, context)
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

    def rate(self, channel: "Channel", u: Optional[Tensor], value: Optional[Tensor],
             context: Optional[Tensor] = None) -> Tensor:
        assert u is not None
        return channel.rate(u, self.log2p())

    @torch.no_grad()
    def update(self, channel: "Channel", u: Tensor, context: Optional[Tensor] = None,
               weight: Optional[Tensor] = None) -> None:
        self.fit_counts(channel.symbol_counts(u, len(self.shape), weight))

    @torch.no_grad()
    def fit_counts(self, counts: Tensor) -> None:
        """Fit to expected symbol counts ``(*shape, M)`` of one batch."""
        fit = counts.to(self.probs) + self.smoothing
        self._average(self.probs, fit / fit.sum(-1, keepdim=True))

    def tables(self, eps: Optional[Tensor], context: Optional[Tensor] = None) -> Tensor:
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
    reads_value = True

    def __init__(self, shape: tuple[int, ...], levels: int, step: float, decay: float = 0.9, bins: int = 256,
                 smoothing: float = 0.05) -> None:
        super().__init__(shape, levels, decay)
        if not step > 0 or bins < 2 or not smoothing > 0:
            raise ValueError(f"dither prior needs step > 0, bins >= 2 and smoothing > 0; got {step}, {bins}, {smoothing}")
        self.step, self.bins, self.smoothing = float(step), int(bins), float(smoothing)
        self.register_buffer("density", torch.full((*self._groups, *self.shape, self.bins), 1.0 / self.bins))

    @property
    def _groups(self) -> tuple[int, ...]:
        """Leading dims of :attr:`density` before the element shape (none: one density per element)."""
        return ()

    def _rows(self, context: Optional[Tensor], like: Tensor) -> Tensor:
        """The density row of each element of ``like`` ``(..., *shape)``, broadcastable to it."""
        return torch.arange(math.prod(self.shape), device=like.device).reshape(self.shape)

    def cdf(self, x: Tensor, context: Optional[Tensor] = None) -> Tensor:
        """:math:`F(x)` for ``x`` ``(..., *shape)`` (clamped to ``[0, 1]``), differentiable in ``x``."""
        rows = self.density.reshape(-1, self.bins)
        pos = x.clamp(0.0, 1.0) * self.bins
        cell = pos.detach().floor().clamp_(max=self.bins - 1).long()
        row = self._rows(context, x)
        mass = rows.reshape(-1)
        edges = F.pad(rows.cumsum(-1), (1, 0)).reshape(-1)  # F at cell edges
        return edges[row * (self.bins + 1) + cell] + (pos - cell) * mass[row * self.bins + cell]

    def rate(self, channel: "Channel", u: Optional[Tensor], value: Optional[Tensor],
             context: Optional[Tensor] = None) -> Tensor:
        assert value is not None
        half = self.step / 2
        p = self.cdf(value + half, context) - self.cdf(value - half, context)
        return -torch.log2(p.clamp_min(1e-12))

    @torch.no_grad()
    def update(self, channel: "Channel", u: Tensor, context: Optional[Tensor] = None,
               weight: Optional[Tensor] = None) -> None:
        z = u.detach()
        cell = (z * self.bins).floor().clamp_(0, self.bins - 1).long()
        index = (self._rows(context, z) * self.bins + cell).reshape(-1)
        w = None if weight is None else weight.double().reshape(*weight.shape, *[1] * len(self.shape)).expand(z.shape)
        counts = torch.bincount(index, None if w is None else w.reshape(-1), minlength=self.density.numel())
        counts = counts.to(self.density) + self.smoothing
        counts = counts.reshape(self.density.shape)
        self._average(self.density, counts / counts.sum(-1, keepdim=True))

    def tables(self, eps: Optional[Tensor], context: Optional[Tensor] = None) -> Tensor:
        if eps is None:
            raise ValueError("the dither prior codes given the dither: pass the transmission's eps")
        count = eps.shape[0]
        k = torch.arange(self.levels, dtype=self.density.dtype, device=self.density.device)
        zhat = (k - eps.reshape(count, *self.shape, 1).to(self.density)) * self.step  # (count, *shape, M)
        half = self.step / 2
        flat = zhat.movedim(-1, 0)  # (M, count, *shape): cdf broadcasts over the leading dims
        p = (self.cdf(flat + half, context) - self.cdf(flat - half, context)).movedim(0, -1)
        return p.reshape(count, -1, self.levels).double()

    @property
    def parameter_bits(self) -> int:
        return 32 * (self.bins - 1) * math.prod(self.shape) * math.prod(self._groups)

    def extra_repr(self) -> str:
        return (f"shape={self.shape}, levels={self.levels}, step={self.step:.4g}, bins={self.bins}, "
                f"decay={self.decay}, smoothing={self.smoothing}")


class SideDitherPrior(DitherPrior):
    r"""A :class:`DitherPrior` per context: the receiver's own sender output ``c`` in ``[0, 1]`` for
    the same element, bucketed into ``contexts`` equal cells, selects the density of ``z``:

    .. math:: p(k \mid \epsilon, c) = F_{\lfloor C c \rfloor}(\hat z + \tfrac d2) - F_{\lfloor C c \rfloor}(\hat z - \tfrac d2).

    The receiver computes ``c`` itself (its own projection, which it reads without the channel), so
    coding under it sends nothing more; a graph whose neighbours resemble each other then pays for
    what the receiver cannot guess. ``contexts = 1`` is the :class:`DitherPrior`.

    Args:
        shape, levels, step, decay, bins, smoothing: see :class:`DitherPrior`.
        contexts: ``C >= 1``, the buckets of the receiver's value.

    Shapes: ``context`` like the messages, ``(..., *shape)``; :attr:`density` ``(C, *shape, bins)``.
    """

    needs_context = True

    def __init__(self, shape: tuple[int, ...], levels: int, step: float, decay: float = 0.9, bins: int = 256,
                 smoothing: float = 0.05, contexts: int = 8) -> None:
        if contexts < 1:
            raise ValueError(f"side prior needs contexts >= 1, got {contexts}")
        self.contexts = int(contexts)
        super().__init__(shape, levels, step, decay, bins, smoothing)

    @property
    def _groups(self) -> tuple[int, ...]:
        return (self.contexts,)

    def _rows(self, context: Optional[Tensor], like: Tensor) -> Tensor:
        if context is None:
            raise ValueError("the side prior codes given the receiver's own value: pass the messages' context")
        n = math.prod(self.shape)
        bucket = (context.detach() * self.contexts).floor().clamp_(0, self.contexts - 1).long()
        return bucket.to(like.device) * n + super()._rows(None, like)

    def extra_repr(self) -> str:
        return f"{super().extra_repr()}, contexts={self.contexts}"


PRIOR_KINDS = ("factorized", "dithered", "side")


def build_prior(kind: str, channel: "Channel", shape: tuple[int, ...], decay: float = 0.9,
                contexts: int = 8) -> Optional[Prior]:
    """The prior ``kind`` (``model.prior``) for messages of ``shape`` on ``channel``; None for a
    channel that sends no symbols or does not model them (:attr:`Channel.models_symbols`).
    ``"dithered"`` and ``"side"`` (with ``contexts`` buckets) need a subtractively dithered quantizer."""
    if kind not in PRIOR_KINDS:
        raise ValueError(f"model.prior must be one of {', '.join(PRIOR_KINDS)}; got {kind!r}")
    levels = channel.alphabet_size
    if levels is None or not channel.models_symbols:
        return None
    if kind == "factorized":
        return SymbolPrior(shape, levels, decay=decay)
    step = channel.quantizer_step
    if step is None:
        raise ValueError(f"model.prior={kind} needs a dithered quantizer; channel {channel.label()!r} is not one "
                         f"(use model.prior=factorized)")
    if kind == "side":
        return SideDitherPrior(shape, levels, step, decay=decay, contexts=contexts)
    return DitherPrior(shape, levels, step, decay=decay)


def fit_table(symbols: Tensor, levels: int, smoothing: float = 0.5) -> Tensor:
    """The table ``(n, levels)`` of a :class:`SymbolPrior` fitted at once to messages ``(count, n)``."""
    prior = SymbolPrior((symbols.shape[-1],), levels, decay=0.0, smoothing=smoothing)
    prior.fit_counts(F.one_hot(symbols.long(), levels).sum(0).double())
    return prior.table()
