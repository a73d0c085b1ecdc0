r"""Entropy-coded message streams: a learned prior over symbols and a range coder behind an interface.

A sender and a receiver that share a prior :math:`p_j(k)` for each message element ``j`` can send
symbols ``k`` in about :math:`\sum -\log_2 p_j(k)` bits, the *rate*, instead of the Elias-gamma
framing's :math:`2L+1` bits per element. :class:`SymbolPrior` is that prior (factorized: one
categorical per element); :class:`EntropyCoder` is the interface of the coder, and
:class:`AnsCoder` implements it with `constriction <https://bamler-lab.github.io/constriction/>`_'s
asymmetric numeral systems (ANS) coder, which codes a whole batch of messages as one stream.

Stream layout (big-endian header, then the coder's 32-bit words, little-endian)::

    magic b"DA" | version u8 | levels u32 | elements u32 | count u64 | crc32 u32 | ANS words

The header is 23 bytes (:data:`HEADER_BITS`); ``elements`` is the message length ``n`` the prior
was made for and ``count`` the number of messages, so a receiver with another prior or message
length refuses the stream. The CRC32 covers the header fields and the words.
"""

from __future__ import annotations

import math
import struct
import zlib
from abc import ABC, abstractmethod

import numpy as np
import torch
from torch import Tensor, nn

MAGIC = b"DA"
VERSION = 1
_HEADER = struct.Struct(">2sBIIQI")
_PREFIX = struct.Struct(">2sBIIQ")
HEADER_BITS = _HEADER.size * 8


class EntropyCoder(ABC):
    """Codes ``(count, n)`` symbols with per-element probability tables ``(n, levels)`` into bytes."""

    @abstractmethod
    def encode(self, symbols: np.ndarray, probs: np.ndarray) -> bytes:
        """The stream of ``symbols`` (int, ``(count, n)``, values ``0..levels-1``) under ``probs``."""

    @abstractmethod
    def decode(self, data: bytes, probs: np.ndarray) -> np.ndarray:
        """Inverse of :meth:`encode` (raises ``ValueError`` on a stream that is not one)."""


class AnsCoder(EntropyCoder):
    """ANS with constriction's categorical models (24-bit fixed-point probabilities, every symbol
    representable), one model per element, shared by all ``count`` messages of the stream."""

    @staticmethod
    def _models(probs: np.ndarray) -> list:
        import constriction

        return [constriction.stream.model.Categorical(p, perfect=False) for p in probs]

    def encode(self, symbols: np.ndarray, probs: np.ndarray) -> bytes:
        import constriction

        symbols, probs = _check(symbols, probs)
        count, n = symbols.shape
        coder = constriction.stream.stack.AnsCoder()
        models = self._models(probs)
        for j in reversed(range(n)):  # a stack: encode backwards, decode forwards
            coder.encode_reverse(np.ascontiguousarray(symbols[:, j], dtype=np.int32), models[j])
        words = coder.get_compressed().astype("<u4").tobytes()
        prefix = _PREFIX.pack(MAGIC, VERSION, probs.shape[1], n, count)
        return _HEADER.pack(MAGIC, VERSION, probs.shape[1], n, count, zlib.crc32(words, zlib.crc32(prefix))) + words

    def decode(self, data: bytes, probs: np.ndarray) -> np.ndarray:
        import constriction

        if len(data) < _HEADER.size or (len(data) - _HEADER.size) % 4:
            raise ValueError(f"not an entropy-coded stream: {len(data)} bytes")
        magic, version, levels, n, count, crc = _HEADER.unpack_from(data)
        if magic != MAGIC or version != VERSION:
            raise ValueError("not an entropy-coded stream (bad magic or version)")
        words = data[_HEADER.size:]
        if zlib.crc32(words, zlib.crc32(data[:_PREFIX.size])) != crc:
            raise ValueError("entropy-coded stream corrupted or truncated: CRC32 mismatch")
        if (n, levels) != tuple(probs.shape):
            raise ValueError(f"stream of {n} elements at {levels} levels, the prior has {tuple(probs.shape)}")
        coder = constriction.stream.stack.AnsCoder(np.frombuffer(words, dtype="<u4").astype(np.uint32))
        out = np.empty((count, n), dtype=np.int64)
        for j, model in enumerate(self._models(np.asarray(probs, dtype=np.float64))):
            out[:, j] = coder.decode(model, count)
        if not coder.is_empty():
            raise ValueError("entropy-coded stream corrupted: words left after the last symbol")
        return out


def _check(symbols: np.ndarray, probs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    symbols = np.asarray(symbols)
    probs = np.asarray(probs, dtype=np.float64)
    if symbols.ndim != 2 or probs.ndim != 2 or symbols.shape[1] != probs.shape[0]:
        raise ValueError(f"symbols (count, n) and probs (n, levels) expected, got {symbols.shape} and {probs.shape}")
    if symbols.size and (symbols.min() < 0 or symbols.max() >= probs.shape[1]):
        raise ValueError(f"symbols must lie in 0..{probs.shape[1] - 1}")
    return symbols, probs


def information_bits(symbols: Tensor, probs: Tensor) -> float:
    """The model's rate of ``symbols`` ``(count, n)``: :math:`\\sum -\\log_2 p_j(k)` under ``probs`` ``(n, M)``."""
    p = probs.double() / probs.double().sum(-1, keepdim=True)
    return float(-torch.log2(p.gather(-1, symbols.long().t()).t()).sum())


class SymbolPrior(nn.Module):
    r"""A factorized categorical prior over the ``levels`` symbols of each element of a message.

    The probabilities are a buffer fitted, not a parameter stepped: after every training batch
    :meth:`update` moves them towards the batch's expected symbol frequencies (counts of the
    channel's symbol distribution, e.g. the two neighbouring levels the dither picks between),

    .. math:: p_j \leftarrow \beta\, p_j + (1 - \beta)\, \frac{c_j + \alpha}{\sum_k c_{jk} + \alpha M},

    which is the minimiser of the rate term (expected :math:`-\log_2 p_j(k)`) at the current
    messages, smoothed over batches. The sender is trained through the rate term against the
    current prior (``loss.rate``); the prior never changes the model's gradients or randomness.

    Args:
        shape: the message's element shape (e.g. ``(heads, channels)`` or ``(n,)``).
        levels: ``M``, the channel's alphabet size.
        decay: ``beta`` in ``[0, 1)``.
        smoothing: ``alpha > 0``, pseudo-counts that keep every symbol codable.

    Shapes: :attr:`probs` ``(*shape, M)``; :meth:`table` ``(n, M)`` with ``n = prod(shape)``.
    """

    probs: Tensor

    def __init__(self, shape: tuple[int, ...], levels: int, decay: float = 0.9, smoothing: float = 0.5) -> None:
        super().__init__()
        if not 0.0 <= decay < 1.0 or not smoothing > 0.0:
            raise ValueError(f"prior decay must lie in [0, 1) and smoothing be > 0, got {decay}, {smoothing}")
        self.shape, self.levels, self.decay, self.smoothing = tuple(shape), int(levels), float(decay), float(smoothing)
        self.register_buffer("probs", torch.full((*self.shape, self.levels), 1.0 / self.levels))
        self.register_buffer("updates", torch.zeros((), dtype=torch.long))

    def log2p(self) -> Tensor:
        """``log2`` of the probabilities, ``(*shape, M)`` (a constant: no gradient reaches the prior)."""
        return torch.log2(self.probs)

    def table(self) -> Tensor:
        """The probabilities per element, flattened to ``(n, M)`` (what the coder and receiver use)."""
        return self.probs.reshape(-1, self.levels)

    @torch.no_grad()
    def update(self, counts: Tensor) -> None:
        """Fit to expected symbol counts ``(*shape, M)`` of one batch (the first update replaces the
        uniform start)."""
        fit = (counts.to(self.probs) + self.smoothing)
        fit = fit / fit.sum(-1, keepdim=True)
        beta = self.decay if int(self.updates) else 0.0
        self.probs.mul_(beta).add_(fit, alpha=1.0 - beta)
        self.updates += 1

    @property
    def parameter_bits(self) -> int:
        """Bits to send the prior once (32-bit floats, ``M - 1`` free per element)."""
        return 32 * (self.levels - 1) * math.prod(self.shape)

    def extra_repr(self) -> str:
        return f"shape={self.shape}, levels={self.levels}, decay={self.decay}, smoothing={self.smoothing}"
