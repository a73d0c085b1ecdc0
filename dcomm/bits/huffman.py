"""A uniquely decodable code over whole messages: a Huffman codebook agreed in advance.

The thesis's accounting (:func:`dcomm.bits.symbol_code.payload_bits`) treats message boundaries as free;
:func:`dcomm.bits.framed.encode_stream` frames every element (``2 L + 1`` bits each), which costs at
least one bit per element. When a trained sender maps each observation to one of a few messages,
a code over *whole* messages is far shorter: :class:`MessageCodebook` fits a Huffman code to the
message frequencies seen on held-out episodes (sender and receiver agree on it before
communicating, like the model's weights, so it is not sent), plus an escape codeword after which a
message never seen at fit time follows element by element in ``ceil(log2 M)`` bits. The code is
prefix-free, so a stream of messages decodes without separators.

With memory (``previous`` given to :meth:`~MessageCodebook.fit`, ``encode`` and ``decode``: each
message's predecessor from the same sender, ``-1`` rows where there is none), one more codeword,
:data:`REPEAT`, stands for "the same message as this sender's previous one". The receiver holds
that message already (it decoded it a step earlier), so the code stays uniquely decodable; it is
a code with memory, so its average may fall below the entropy of a single message.

Stream layout (big-endian)::

    magic b"DM" | version u8 | count u64 | crc32 u32 | codeword bits, zero padded

The CRC32 covers magic, version, count and the body.
"""

from __future__ import annotations

import heapq
import math
import struct
import zlib
from collections import Counter

import numpy as np
import torch
from torch import Tensor

MAGIC = b"DM"
VERSION = 1
_HEADER = struct.Struct(">2sBQI")
_PREFIX = struct.Struct(">2sBQ")
HEADER_BITS = _HEADER.size * 8
REPEAT = "repeat"  # codebook key of "same as the sender's previous message"
_NONE = object()  # no codeword matched (None is the escape's key)
#: A longer stream's bits are counted from its codeword lengths, its head round-tripped
ROUND_TRIP_MESSAGES = 1 << 13


def huffman_lengths(counts: dict) -> dict:
    """Codeword length of every key of ``counts`` (all counts > 0) in an optimal prefix code."""
    if not counts:
        raise ValueError("need at least one symbol")
    if len(counts) == 1:
        return {next(iter(counts)): 1}
    keys = sorted(counts, key=repr)
    heap = [(counts[key], i) for i, key in enumerate(keys)]  # (count, node); ties go to the older node
    heapq.heapify(heap)
    parent = [0] * (2 * len(keys) - 1)
    for node in range(len(keys), len(parent)):
        c1, n1 = heapq.heappop(heap)
        c2, n2 = heapq.heappop(heap)
        parent[n1] = parent[n2] = node
        heapq.heappush(heap, (c1 + c2, node))
    depth = [0] * len(parent)
    for node in range(len(parent) - 2, -1, -1):  # parents are newer than their children
        depth[node] = depth[parent[node]] + 1
    return dict(zip(keys, depth))


def canonical_codes(lengths: dict) -> dict:
    """Canonical prefix codewords (bit strings) for the given lengths; ties broken by ``repr``."""
    code, prev, out = 0, 0, {}
    for key, length in sorted(lengths.items(), key=lambda kv: (kv[1], repr(kv[0]))):
        code <<= length - prev
        out[key] = format(code, f"0{length}b")
        code, prev = code + 1, length
    return out


class MessageCodebook:
    """Prefix code over messages ``(..., length)`` of symbols in ``0..levels-1``.

    Args:
        levels: symbols per element ``M``.
        codes: codeword (bit string) of each known message (a tuple of ints) and of ``None``,
            the escape.
    """

    def __init__(self, levels: int, length: int, codes: dict) -> None:
        if None not in codes:
            raise ValueError("codes must include the escape codeword (key None)")
        self.levels, self.length, self.codes = levels, length, codes
        self.raw_bits = max(1, math.ceil(math.log2(levels)))
        self._decode = {word: key for key, word in codes.items()}
        self._lengths = sorted({len(word) for word in codes.values()})
        self._bits = {key: np.frombuffer(word.encode(), dtype=np.uint8) - ord("0") for key, word in codes.items()}

    @classmethod
    def fit(cls, messages: Tensor, levels: int, previous: Tensor | None = None) -> "MessageCodebook":
        """Huffman code for the frequencies of ``messages`` ``(..., length)``; escape weight 1.
        With ``previous`` (same shape), repeats of the predecessor count as :data:`REPEAT`."""
        flat = _rows(messages)
        keys = _keys(flat, None if previous is None else _rows(previous, flat.shape[1]))
        counts = Counter(keys)
        counts[None] = 1
        if previous is not None:
            counts[REPEAT] += 1  # always decodable, even if no repeat was seen at fit time
        return cls(levels, flat.shape[1], canonical_codes(huffman_lengths(counts)))

    def _message_keys(self, messages: Tensor, previous: Tensor | None) -> list:
        flat = _rows(messages, self.length)
        if flat.size and (flat.min() < 0 or flat.max() >= self.levels):
            raise ValueError(f"symbols must lie in 0..{self.levels - 1}")
        if previous is not None and REPEAT not in self.codes:
            raise ValueError("this codebook has no memory (fit it with previous=...)")
        return _keys(flat, None if previous is None else _rows(previous, self.length))

    def body_bits(self, messages: Tensor, previous: Tensor | None = None) -> int:
        """Codeword bits of ``messages``, escapes included (no header, no padding)."""
        keys = self._message_keys(messages, previous)
        escape = len(self.codes[None]) + self.raw_bits * self.length
        return sum(len(word) if (word := self.codes.get(k)) is not None else escape for k in keys)

    def encode(self, messages: Tensor, previous: Tensor | None = None) -> bytes:
        """The stream of ``messages``; with ``previous`` (each one's predecessor, ``-1`` rows for
        none), a message equal to its predecessor is sent as the :data:`REPEAT` codeword."""
        keys = self._message_keys(messages, previous)
        escaped = [i for i, k in enumerate(keys) if k not in self.codes]
        raw = _raw_bits(_rows(messages, self.length)[escaped], self.raw_bits)
        pieces, escape, row = [], self._bits[None], iter(raw)
        for k in keys:
            word = self._bits.get(k)
            pieces += [word] if word is not None else [escape, next(row)]
        body = np.packbits(np.concatenate(pieces)).tobytes() if pieces else b""
        count = len(keys)
        crc = zlib.crc32(body, zlib.crc32(_PREFIX.pack(MAGIC, VERSION, count)))
        return _HEADER.pack(MAGIC, VERSION, count, crc) + body

    def stream_bits(self, messages: Tensor, previous: Tensor | None = None) -> int:
        """Bits :meth:`encode` of ``messages`` takes, header and padding included, from the codeword lengths."""
        return HEADER_BITS + 8 * math.ceil(self.body_bits(messages, previous) / 8)

    def coded_bits(self, messages: Tensor, previous: Tensor | None = None) -> int:
        """Bits of :meth:`encode` of ``messages``, after checking that the stream decodes back exactly.
        Beyond :data:`ROUND_TRIP_MESSAGES` messages the count comes from the codeword lengths
        (:meth:`stream_bits`, exact), after the first :data:`ROUND_TRIP_MESSAGES` were encoded, decoded
        back and found to take their own count."""
        count = _rows(messages).shape[0]
        if count > ROUND_TRIP_MESSAGES:
            head = messages.reshape(count, -1)[:ROUND_TRIP_MESSAGES]
            before = None if previous is None else previous.reshape(count, -1)[:ROUND_TRIP_MESSAGES]
            if self.coded_bits(head, before) != self.stream_bits(head, before):
                raise RuntimeError("message-code stream length differs from its codeword lengths")
            return self.stream_bits(messages, previous)
        coded = self.encode(messages, previous=previous)
        if not torch.equal(self.decode(coded, previous=previous), messages):
            raise RuntimeError("message-code round trip failed")  # a bug, never a user error
        return 8 * len(coded)

    def decode(self, data: bytes, previous: Tensor | None = None) -> Tensor:
        """Messages ``(count, length)`` int64; ``ValueError`` on a bad, truncated or corrupt stream,
        or on a :data:`REPEAT` whose predecessor the receiver does not hold (``previous``)."""
        prev = None if previous is None else _rows(previous, self.length).tolist()
        if len(data) < _HEADER.size:
            raise ValueError(f"stream truncated: {len(data)} bytes, header needs {_HEADER.size}")
        magic, version, count, crc = _HEADER.unpack_from(data)
        if magic != MAGIC or version != VERSION:
            raise ValueError("not a dcomm message-code stream (bad magic or version)")
        body = data[_HEADER.size:]
        if zlib.crc32(body, zlib.crc32(data[: _PREFIX.size])) != crc:
            raise ValueError("stream corrupted or truncated: CRC32 mismatch")
        bits = (np.unpackbits(np.frombuffer(body, dtype=np.uint8)) + ord("0")).tobytes().decode()
        raw_len = self.raw_bits * self.length
        out, escapes, pos, n = [], [], 0, len(bits)
        lookup, lengths = self._decode.get, self._lengths
        for i in range(count):
            for length in lengths:  # the shortest codeword that matches (the code is prefix-free)
                key = lookup(bits[pos: pos + length], _NONE)
                if key is not _NONE and pos + length <= n:
                    break
            else:
                raise ValueError(f"stream truncated or corrupted inside message {i} of {count}")
            pos += len(self.codes[key])
            if key == REPEAT:
                if prev is None or i >= len(prev) or min(prev[i]) < 0:
                    raise ValueError(f"message {i} repeats a previous message the receiver does not hold")
                key = tuple(prev[i])
            elif key is None:
                if pos + raw_len > n:
                    raise ValueError(f"stream truncated inside escaped message {i} of {count}")
                escapes.append((i, pos))
                key, pos = (0,) * self.length, pos + raw_len
            out.append(key)
        if n - pos >= 8 or "1" in bits[pos:]:
            raise ValueError("stream corrupted: trailing data after the last message")
        out = np.array(out, dtype=np.int64).reshape(count, self.length)
        if escapes:
            rows, starts = map(np.array, zip(*escapes))
            flat = np.frombuffer(bits.encode(), dtype=np.uint8) - ord("0")
            raw = flat[starts[:, None] + np.arange(raw_len)].reshape(len(rows), self.length, self.raw_bits)
            symbols = (raw.astype(np.int64) << np.arange(self.raw_bits - 1, -1, -1)).sum(-1)
            bad = np.flatnonzero(symbols.max(1) >= self.levels)
            if bad.size:
                raise ValueError(f"stream corrupted: escaped message {rows[bad[0]]} has a symbol >= {self.levels}")
            out[rows] = symbols
        return torch.from_numpy(out)


def _raw_bits(rows: np.ndarray, width: int) -> np.ndarray:
    """Each row's symbols in ``width`` bits each, most significant first: ``(rows, length * width)`` 0/1."""
    return ((rows[:, :, None] >> np.arange(width - 1, -1, -1)) & 1).astype(np.uint8).reshape(len(rows), rows.shape[1] * width)


def _keys(flat: np.ndarray, previous: np.ndarray | None) -> list:
    """Codebook key of each message row: the tuple, or :data:`REPEAT` if it equals its predecessor."""
    rows = list(map(tuple, flat.tolist()))
    if previous is None:
        return rows
    if previous.shape != flat.shape:
        raise ValueError(f"previous must have the messages' shape {flat.shape}, got {previous.shape}")
    same = (previous == flat).all(axis=1).tolist()
    return [REPEAT if rep else row for row, rep in zip(rows, same)]


def _rows(messages: Tensor, length: int | None = None) -> np.ndarray:
    m = torch.as_tensor(messages)
    if m.dtype.is_floating_point:
        raise TypeError("messages must be integer symbols")
    if m.dim() < 1 or (length is not None and m.shape[-1] != length):
        raise ValueError(f"messages must have shape (..., {length or 'length'}), got {tuple(m.shape)}")
    return m.detach().reshape(-1, m.shape[-1]).cpu().numpy().astype(np.int64)
