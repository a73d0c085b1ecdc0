"""dcomm.bits.ans: the ANS stream (exact round trip, framing and checks, rate within a fraction of a
percent of the information content), with shared and per-message tables."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from dcomm.bits.ans import HEADER_BITS, AnsCoder, information_bits


def _stream(count=20000, n=5, levels=16, seed=0):
    rng = np.random.default_rng(seed)
    probs = rng.dirichlet(np.full(levels, 0.3), size=n)
    symbols = np.stack([rng.choice(levels, size=count, p=probs[j]) for j in range(n)], 1)
    return symbols, probs


def test_ans_round_trip_and_rate_within_a_tenth_of_a_percent():
    symbols, probs = _stream()
    coder = AnsCoder()
    data = coder.encode(symbols, probs)
    assert np.array_equal(coder.decode(data, probs), symbols)
    info = information_bits(torch.from_numpy(symbols), torch.from_numpy(probs))
    body = 8 * len(data) - HEADER_BITS
    assert HEADER_BITS == 23 * 8
    assert info <= body + 64 and body <= 1.001 * info + 64


def test_ans_rejects_corrupt_truncated_and_foreign_streams():
    symbols, probs = _stream(count=500)
    coder = AnsCoder()
    data = bytearray(coder.encode(symbols, probs))
    for bad in (bytes(data[:-4]), bytes(data[:10]), b"XX" + bytes(data[2:])):
        with pytest.raises(ValueError):
            coder.decode(bad, probs)
    data[HEADER_BITS // 8 + 3] ^= 0x10  # one flipped bit in the words
    with pytest.raises(ValueError, match="CRC32"):
        coder.decode(bytes(data), probs)
    with pytest.raises(ValueError, match="prior"):
        coder.decode(coder.encode(symbols, probs), probs[:, :8])
    with pytest.raises(ValueError, match="lie in"):
        coder.encode(symbols + 16, probs)


def test_empty_stream_round_trips():
    probs = np.full((3, 4), 0.25)
    coder = AnsCoder()
    empty = np.zeros((0, 3), dtype=np.int64)
    assert coder.decode(coder.encode(empty, probs), probs).shape == (0, 3)


def test_per_message_tables_round_trip_and_match_their_information():
    rng = np.random.default_rng(5)
    probs = rng.dirichlet(np.full(8, 0.5), size=(3000, 4))
    symbols = (probs.cumsum(-1) < rng.random((3000, 4, 1))).sum(-1)
    coder = AnsCoder()
    data = coder.encode(symbols, probs)
    assert np.array_equal(coder.decode(data, probs), symbols)
    info = information_bits(torch.from_numpy(symbols), torch.from_numpy(probs))
    assert info - 64 <= 8 * len(data) - HEADER_BITS <= 1.01 * info + 64
    with pytest.raises(ValueError):
        coder.decode(data, probs[:100])
