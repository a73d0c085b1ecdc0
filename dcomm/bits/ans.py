r"""Entropy-coded message streams: the coder behind an interface.

A sender and a receiver that share a prior :math:`p(k)` for each message element (a
:class:`~dcomm.bits.priors.Prior`) can send symbols ``k`` in about :math:`\sum -\log_2 p(k)` bits, the
*rate*, instead of the Elias-gamma framing's :math:`2L+1` bits per element.
:class:`EntropyCoder` is the interface of the coder, and :class:`AnsCoder` implements it with `constriction <https://bamler-lab.github.io/constriction/>`_'s
asymmetric numeral systems (ANS) coder, which codes a whole batch of messages as one stream.

Stream layout (big-endian header, then the coder's 32-bit words, little-endian)::

    magic b"DA" | version u8 | levels u32 | elements u32 | count u64 | crc32 u32 | ANS words

The header is 23 bytes (:data:`HEADER_BITS`); ``elements`` is the message length ``n`` the prior
was made for and ``count`` the number of messages, so a receiver with another prior or message
length refuses the stream. The CRC32 covers the header fields and the words.
"""

from __future__ import annotations

import struct
import zlib
from abc import ABC, abstractmethod

import numpy as np
import torch
from torch import Tensor

MAGIC = b"DA"
VERSION = 1
_HEADER = struct.Struct(">2sBIIQI")
_PREFIX = struct.Struct(">2sBIIQ")
HEADER_BITS = _HEADER.size * 8


class EntropyCoder(ABC):
    """Codes ``(count, n)`` symbols into bytes under probability tables: one per element ``(n, levels)``
    shared by all messages, or one per symbol ``(count, n, levels)`` (e.g. conditioned on the dither)."""

    @abstractmethod
    def encode(self, symbols: np.ndarray, probs: np.ndarray) -> bytes:
        """The stream of ``symbols`` (int, ``(count, n)``, values ``0..levels-1``) under ``probs``."""

    @abstractmethod
    def decode(self, data: bytes, probs: np.ndarray) -> np.ndarray:
        """Inverse of :meth:`encode` (raises ``ValueError`` on a stream that is not one)."""


class AnsCoder(EntropyCoder):
    """ANS with constriction's categorical models (24-bit fixed-point probabilities, every symbol
    representable): per element, one model for all ``count`` messages or one per message."""

    @staticmethod
    def _column(probs: np.ndarray, j: int) -> tuple:
        """``(model, *args)`` for element ``j``'s symbols in constriction's encode/decode calls."""
        import constriction

        if probs.ndim == 2:
            return (constriction.stream.model.Categorical(probs[j], perfect=False),)
        return constriction.stream.model.Categorical(perfect=False), np.ascontiguousarray(probs[:, j])

    def encode(self, symbols: np.ndarray, probs: np.ndarray) -> bytes:
        import constriction

        symbols, probs = _check(symbols, probs)
        count, n = symbols.shape
        coder = constriction.stream.stack.AnsCoder()
        for j in reversed(range(n)):  # a stack: encode backwards, decode forwards
            coder.encode_reverse(np.ascontiguousarray(symbols[:, j], dtype=np.int32), *self._column(probs, j))
        words = coder.get_compressed().astype("<u4").tobytes()
        prefix = _PREFIX.pack(MAGIC, VERSION, probs.shape[-1], n, count)
        return _HEADER.pack(MAGIC, VERSION, probs.shape[-1], n, count, zlib.crc32(words, zlib.crc32(prefix))) + words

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
        probs = np.asarray(probs, dtype=np.float64)
        if (n, levels) != tuple(probs.shape[-2:]) or (probs.ndim == 3 and probs.shape[0] != count):
            raise ValueError(f"stream of {count} x {n} elements at {levels} levels, the prior has {tuple(probs.shape)}")
        coder = constriction.stream.stack.AnsCoder(np.frombuffer(words, dtype="<u4").astype(np.uint32))
        out = np.empty((count, n), dtype=np.int64)
        for j in range(n):
            model, *args = self._column(probs, j)
            out[:, j] = coder.decode(model, *args) if args else coder.decode(model, count)
        if not coder.is_empty():
            raise ValueError("entropy-coded stream corrupted: words left after the last symbol")
        return out


def _check(symbols: np.ndarray, probs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    symbols = np.asarray(symbols)
    probs = np.asarray(probs, dtype=np.float64)
    shared = probs.ndim == 2 and symbols.ndim == 2 and symbols.shape[1] == probs.shape[0]
    if not (shared or (probs.ndim == 3 and symbols.shape == probs.shape[:2])):
        raise ValueError(f"symbols (count, n) and probs (n, levels) or (count, n, levels) expected, "
                         f"got {symbols.shape} and {probs.shape}")
    if symbols.size and (symbols.min() < 0 or symbols.max() >= probs.shape[-1]):
        raise ValueError(f"symbols must lie in 0..{probs.shape[-1] - 1}")
    return symbols, probs


def stream_bits(symbols: Tensor, table: Tensor, coder: "EntropyCoder | None" = None) -> int:
    """Bits of one coded stream of ``symbols`` (``(count, n)``, any shape that flattens to it) under
    ``table`` (``(n, M)`` or ``(count, n, M)``), after decoding it and checking it matches (a mismatch
    is a bug, never a user error)."""
    coder = coder or AnsCoder()
    sym = symbols.detach().reshape(-1, table.shape[-2]).cpu().numpy()
    probs = table.detach().cpu().double().numpy()
    data = coder.encode(sym, probs)
    if not np.array_equal(coder.decode(data, probs), sym):
        raise RuntimeError("entropy-coded round trip failed")
    return 8 * len(data)


def information_bits(symbols: Tensor, probs: Tensor) -> float:
    """The model's rate of ``symbols`` ``(count, n)``: :math:`\\sum -\\log_2 p(k)` under ``probs``
    ``(n, M)`` or ``(count, n, M)``."""
    symbols = symbols.reshape(-1, probs.shape[-2]).long()
    p = probs.double() / probs.double().sum(-1, keepdim=True)
    p = p.expand(symbols.shape[0], *p.shape[-2:])
    return float(-torch.log2(p.gather(-1, symbols.unsqueeze(-1))).sum())
