"""The framed stream: the thesis code of :mod:`dcomm.bits.symbol_code` in bytes that a receiver can split.

:func:`encode_stream` frames each codeword with a unary length prefix (``L`` zeros then a one, ``L`` =
codeword length): that is the Elias-gamma code of ``m = k + 1``, ``2 L + 1`` bits per element.
*Framed bits* are what the bytes really take, header and padding included.

Stream layout (big-endian)::

    magic b"DC" | version u8 | levels u32 | count u64 | crc32 u32 | Elias-gamma bits, zero padded

The header is 19 bytes (:data:`HEADER_BITS` = 152 bits). The CRC32 covers the first four header
fields and the body, so a flipped bit anywhere is caught. ``levels`` must lie in ``2 .. 2**32 - 1``
(an alphabet of one symbol carries no information; the field is a u32).
"""


from __future__ import annotations

import numbers
import struct
import zlib

import numpy as np
import torch
from torch import Tensor

from dcomm.bits.symbol_code import payload_bits

MAGIC = b"DC"
VERSION = 2  # 2: the CRC also covers magic, version, levels and count
_HEADER = struct.Struct(">2sBIQI")
_PREFIX = struct.Struct(">2sBIQ")  # the header fields the CRC covers
HEADER_BITS = _HEADER.size * 8
MAX_LEVELS = 2**32 - 1  # the largest level count the u32 header field holds


def wire_bits_of(k: Tensor) -> int:
    """Bits the framed stream of ``k`` occupies, header and padding included."""
    body = 2 * payload_bits(k) + torch.as_tensor(k).numel()
    return HEADER_BITS + 8 * ((body + 7) // 8)


def _gamma_bits(m: np.ndarray) -> np.ndarray:
    """Concatenated Elias-gamma codes of ``m`` as a uint8 0/1 array."""
    L = np.floor(np.log2(m.astype(np.float64))).astype(np.int64)
    width = 2 * L + 1
    start = np.concatenate(([0], np.cumsum(width)[:-1]))
    bits = np.zeros(int(width.sum()), dtype=np.uint8)
    bits[start + L] = 1  # the marker, i.e. the leading one of m
    for j in range(int(L.max(initial=0))):
        sel = L > j
        bits[start[sel] + L[sel] + 1 + j] = (m[sel] >> (L[sel] - 1 - j)) & 1
    return bits


def _gamma_starts(bits: np.ndarray, count: int) -> tuple[np.ndarray, np.ndarray, int]:
    """Start and length ``L`` of each of the first ``count`` Elias-gamma codewords in ``bits``, and
    where the last one ends. The run of zeros from every position (its would-be ``L``) is found at
    once; only the walk from one start to the next is a loop."""
    n = bits.size
    at = np.arange(n + 1)
    ones = np.where(np.append(bits, 1), at, n)  # a sentinel one past the end
    zeros = np.minimum.accumulate(ones[::-1])[::-1] - at
    step, starts, pos, i = (2 * zeros + 1).tolist(), [0] * count, 0, 0
    try:
        for i in range(count):
            starts[i] = pos
            pos += step[pos]
    except IndexError:
        raise ValueError(f"stream truncated inside element {i - 1} of {count}") from None  # it ran past the end
    if pos > n:
        raise ValueError(f"stream truncated inside element {count - 1} of {count}")
    start = np.asarray(starts, dtype=np.int64)
    return start, zeros[start], pos


def encode_stream(k: Tensor, levels: int) -> bytes:
    """Encode symbols ``k`` (any shape, values ``0..levels-1``) into framed bytes.

    The receiver needs the shape (it knows how many elements a message has); the stream carries
    the element count and a CRC32 of the body so truncation and corruption are detected.

    Raises:
        ValueError: if ``levels`` is not an integer in ``2 .. 2**32 - 1`` (bools and floats are
            rejected), or a symbol lies outside ``0..levels-1``.
        TypeError: if the symbols are floating point.
    """
    if isinstance(levels, bool) or not isinstance(levels, numbers.Integral) or not 2 <= levels <= MAX_LEVELS:
        raise ValueError(f"levels must be an integer in 2..{MAX_LEVELS} (2 <= levels < 2**32), got {levels!r}")
    levels = int(levels)
    k = torch.as_tensor(k)
    if k.dtype.is_floating_point:
        raise TypeError("symbols must be integers")
    flat = k.detach().reshape(-1).cpu().numpy().astype(np.int64)
    body = encode_body(flat, levels)
    crc = zlib.crc32(body, zlib.crc32(_PREFIX.pack(MAGIC, VERSION, levels, flat.size)))
    return _HEADER.pack(MAGIC, VERSION, levels, flat.size, crc) + body


def decode_stream(data: bytes) -> tuple[Tensor, int]:
    """Decode :func:`encode_stream` output: returns flat int64 symbols and ``levels``.

    Raises:
        ValueError: on a bad header, a CRC mismatch, a truncated body, a symbol out of range,
            or non-zero padding.
    """
    if len(data) < _HEADER.size:
        raise ValueError(f"stream truncated: {len(data)} bytes, header needs {_HEADER.size}")
    magic, version, levels, count, crc = _HEADER.unpack_from(data)
    if magic != MAGIC or version != VERSION:
        raise ValueError("not a dcomm message stream (bad magic or version)")
    body = data[_HEADER.size :]
    if zlib.crc32(body, zlib.crc32(data[: _PREFIX.size])) != crc:
        raise ValueError("stream corrupted or truncated: CRC32 mismatch")
    return decode_body(body, count, levels), levels


def encode_body(symbols: np.ndarray, levels: int) -> bytes:
    """The Elias-gamma codes of ``symbols`` (flat int64, values ``0..levels-1``), zero padded to
    bytes, with no header: what :func:`encode_stream` frames, and what a per-message frame carries."""
    if symbols.size and (symbols.min() < 0 or symbols.max() >= levels):
        raise ValueError(f"symbols must lie in 0..{levels - 1}")
    return np.packbits(_gamma_bits(symbols + 1)).tobytes() if symbols.size else b""


def encode_bodies(symbols: np.ndarray, levels: int) -> list[bytes]:
    """:func:`encode_body` of each row of ``symbols`` ``(R, n)`` (int64), computed for all rows at once."""
    if symbols.size and (symbols.min() < 0 or symbols.max() >= levels):
        raise ValueError(f"symbols must lie in 0..{levels - 1}")
    rows, n = symbols.shape
    if not n:
        return [b""] * rows
    m = symbols + 1
    L = np.floor(np.log2(m.astype(np.float64))).astype(np.int64)
    width = 2 * L + 1
    start = np.cumsum(width, axis=1) - width
    total = width.sum(1)
    bits = np.zeros((rows, int(total.max(initial=0) + 7) // 8 * 8), dtype=np.uint8)
    r = np.broadcast_to(np.arange(rows)[:, None], L.shape)
    bits[r, start + L] = 1  # the marker, i.e. the leading one of m
    for j in range(int(L.max(initial=0))):
        sel = L > j
        bits[r[sel], start[sel] + L[sel] + 1 + j] = (m[sel] >> (L[sel] - 1 - j)) & 1
    packed = np.packbits(bits, axis=1)
    width_bytes, data = packed.shape[1], packed.tobytes()
    return [data[i * width_bytes:i * width_bytes + b] for i, b in enumerate(((total + 7) // 8).tolist())]


def decode_body(body: bytes, count: int, levels: int) -> Tensor:
    """Inverse of :func:`encode_body`: ``count`` int64 symbols.

    Raises:
        ValueError: on a truncated body, a symbol out of range, or non-zero padding.
    """
    if count > 8 * len(body):  # every element takes at least one bit
        raise ValueError(f"stream truncated: {count} elements cannot fit in {len(body)} body bytes")
    bits = np.unpackbits(np.frombuffer(body, dtype=np.uint8))
    starts, L, end = _gamma_starts(bits, count)
    wide = np.flatnonzero(L >= 32)  # m >= 2**L > any u32 level count (and would overflow int64)
    if wide.size:
        raise ValueError(f"stream corrupted: element {wide[0]} decodes to a symbol >= levels {levels}")
    out = np.ones(count, dtype=np.int64)  # m, from its leading one (at start + L) on
    for j in range(int(L.max(initial=0))):
        sel = L > j
        out[sel] = (out[sel] << 1) | bits[starts[sel] + L[sel] + 1 + j]
    bad = np.flatnonzero(out > levels)
    if bad.size:
        raise ValueError(f"stream corrupted: element {bad[0]} decodes to {out[bad[0]] - 1} >= levels {levels}")
    out -= 1
    if bits.size - end >= 8 or bits[end:].any():
        raise ValueError("stream corrupted: trailing data after the last element")
    return torch.from_numpy(out)
