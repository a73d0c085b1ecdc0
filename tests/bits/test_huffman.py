"""The message-level Huffman code: optimal lengths, prefix-free, exact round trips, loud failures."""

from __future__ import annotations

import itertools
import math

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from dcomm.bits.huffman import HEADER_BITS, MessageCodebook, canonical_codes, huffman_lengths


def test_huffman_lengths_known_case_and_kraft_equality():
    lengths = huffman_lengths({"a": 1, "b": 1, "c": 2, "d": 4})
    assert lengths == {"d": 1, "c": 2, "a": 3, "b": 3}
    assert sum(2.0 ** -l for l in lengths.values()) == 1.0


def test_huffman_is_optimal_against_brute_force():
    counts = {"a": 5, "b": 2, "c": 2, "d": 1, "e": 1}
    best = math.inf
    # every length assignment that satisfies Kraft is achievable by a prefix code
    for ls in itertools.product(range(1, 6), repeat=len(counts)):
        if sum(2.0 ** -l for l in ls) <= 1.0:
            best = min(best, sum(c * l for c, l in zip(counts.values(), ls)))
    got = huffman_lengths(counts)
    assert sum(counts[k] * got[k] for k in counts) == best


def test_canonical_codes_are_prefix_free_with_the_given_lengths():
    lengths = huffman_lengths({i: c for i, c in enumerate([9, 7, 5, 3, 2, 2, 1, 1])})
    codes = canonical_codes(lengths)
    assert {k: len(w) for k, w in codes.items()} == lengths
    words = list(codes.values())
    assert not any(a != b and b.startswith(a) for a in words for b in words)


def test_deterministic_messages_cost_about_log2_of_their_count():
    """100 equally frequent messages (a sender that names one of 100 cells): 6.64 <= bits < 7.7."""
    g = torch.Generator().manual_seed(0)
    cells = torch.randint(0, 2, (100, 10), generator=g)
    cells[:, :7] = torch.tensor([[(i >> b) & 1 for b in range(7)] for i in range(100)])  # all distinct
    msgs = cells[torch.randint(0, 100, (20000,), generator=g)]
    book = MessageCodebook.fit(msgs, levels=2)
    per_msg = book.body_bits(msgs) / len(msgs)
    counts = torch.unique(msgs, dim=0, return_counts=True)[1].double()
    entropy = float(-(counts / counts.sum() * torch.log2(counts / counts.sum())).sum())
    assert entropy <= per_msg < entropy + 1
    assert abs(per_msg - math.log2(100)) < 0.15


def test_unseen_messages_use_the_escape_and_round_trip():
    book = MessageCodebook.fit(torch.tensor([[0, 1, 2], [0, 1, 2], [3, 3, 3]]), levels=4)
    new = torch.tensor([[1, 2, 3], [0, 1, 2]])
    stream = book.encode(new)
    assert torch.equal(book.decode(stream), new)
    assert book.body_bits(new) == len(book.codes[None]) + 3 * 2 + len(book.codes[(0, 1, 2)])


@settings(max_examples=60, deadline=None)
@given(levels=st.sampled_from([2, 3, 16]), length=st.integers(1, 6), data=st.data())
def test_round_trip_and_exact_size(levels, length, data):
    rows = st.lists(st.integers(0, levels - 1), min_size=length, max_size=length)
    fit = torch.tensor(data.draw(st.lists(rows, min_size=1, max_size=30)))
    msgs = torch.tensor(data.draw(st.lists(rows, min_size=0, max_size=30)), dtype=torch.long).reshape(-1, length)
    book = MessageCodebook.fit(fit, levels)
    stream = book.encode(msgs)
    assert torch.equal(book.decode(stream), msgs)
    assert 8 * len(stream) == HEADER_BITS + 8 * math.ceil(book.body_bits(msgs) / 8)


def test_corruption_and_truncation_raise():
    book = MessageCodebook.fit(torch.randint(0, 16, (50, 4), generator=torch.Generator().manual_seed(1)), 16)
    stream = book.encode(torch.randint(0, 16, (40, 4), generator=torch.Generator().manual_seed(2)))
    for bad in (stream[:-1], stream[:5], stream[:-3] + bytes([stream[-3] ^ 0x10]) + stream[-2:], b"XX" + stream[2:]):
        with pytest.raises(ValueError):
            book.decode(bad)
    with pytest.raises(ValueError, match="0..15"):
        book.encode(torch.tensor([[0, 1, 2, 16]]))
    with pytest.raises(ValueError, match="shape"):
        book.encode(torch.tensor([[0, 1, 2]]))


def _episodes(g: torch.Generator, vocab: torch.Tensor, episodes: int, steps: int, stay: float):
    """Messages of senders that keep their message with probability ``stay`` per step."""
    msgs, prev = [], []
    for _ in range(episodes):
        cur, last = vocab[torch.randint(0, len(vocab), (1,), generator=g)][0], None
        for _ in range(steps):
            if last is not None and torch.rand(1, generator=g).item() > stay:
                cur = vocab[torch.randint(0, len(vocab), (1,), generator=g)][0]
            msgs.append(cur.clone())
            prev.append(torch.full_like(cur, -1) if last is None else last)
            last = cur.clone()
    return torch.stack(msgs), torch.stack(prev)


def test_repeat_codeword_round_trips_and_costs_its_length():
    from dcomm.bits.huffman import REPEAT

    g = torch.Generator().manual_seed(5)
    vocab = torch.randint(0, 4, (50, 6), generator=g)
    fit, fit_prev = _episodes(g, vocab, 200, 10, stay=0.7)
    test, test_prev = _episodes(g, vocab, 50, 10, stay=0.7)
    book = MessageCodebook.fit(fit, 4, previous=fit_prev)
    stream = book.encode(test, previous=test_prev)
    assert torch.equal(book.decode(stream, previous=test_prev), test)
    repeats = (test == test_prev).all(1)
    assert 0.5 < float(repeats.float().mean()) < 0.8
    memoryless = MessageCodebook.fit(fit, 4)
    others = book.body_bits(test[~repeats])  # predecessor-free: every message by its own codeword
    assert book.body_bits(test, previous=test_prev) == int(repeats.sum()) * len(book.codes[REPEAT]) + others
    assert len(book.codes[REPEAT]) == 1  # the most frequent key
    assert book.body_bits(test, previous=test_prev) < 0.6 * memoryless.body_bits(test)


def test_repeat_without_the_predecessor_is_an_error():
    book = MessageCodebook.fit(torch.tensor([[1, 2], [1, 2]]), 4, previous=torch.tensor([[-1, -1], [1, 2]]))
    msgs, prev = torch.tensor([[1, 2], [1, 2]]), torch.tensor([[-1, -1], [1, 2]])
    stream = book.encode(msgs, previous=prev)
    with pytest.raises(ValueError, match="repeats a previous message"):
        book.decode(stream)
    with pytest.raises(ValueError, match="repeats a previous message"):
        book.decode(stream, previous=torch.tensor([[-1, -1], [-1, -1]]))
    with pytest.raises(ValueError, match="no memory"):
        MessageCodebook.fit(msgs, 4).encode(msgs, previous=prev)


def test_a_long_stream_is_counted_from_its_codeword_lengths_exactly(monkeypatch):
    """Beyond ``ROUND_TRIP_MESSAGES`` the bits come from the codeword lengths (the head round-tripped):
    the same count as the stream's own bytes."""
    from dcomm.bits import huffman

    g = torch.Generator().manual_seed(0)
    msgs = torch.randint(0, 4, (500, 3), generator=g)
    book = MessageCodebook.fit(msgs[:200], 4)
    full = 8 * len(book.encode(msgs))
    monkeypatch.setattr(huffman, "ROUND_TRIP_MESSAGES", 50)
    assert book.coded_bits(msgs) == book.stream_bits(msgs) == full
