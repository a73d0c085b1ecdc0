"""dcomm.entropy: the ANS stream (exact round trip, framing and checks, rate within a fraction of a
percent of the information content) and the fitted prior (its update rule, the rate's minimiser)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from dcomm.entropy import HEADER_BITS, AnsCoder, SymbolPrior, information_bits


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


def test_prior_update_is_the_smoothed_frequency_then_an_average():
    prior = SymbolPrior((2,), levels=4, decay=0.5, smoothing=1.0)
    assert torch.allclose(prior.probs, torch.full((2, 4), 0.25))
    first = torch.tensor([[6.0, 2.0, 0.0, 0.0], [0.0, 0.0, 0.0, 8.0]])
    prior.update(first)
    assert torch.allclose(prior.probs[0], torch.tensor([7.0, 3.0, 1.0, 1.0]) / 12)
    prior.update(torch.tensor([[0.0, 0.0, 0.0, 8.0]] * 2))
    assert torch.allclose(prior.probs[0], 0.5 * torch.tensor([7.0, 3.0, 1.0, 1.0]) / 12
                          + 0.5 * torch.tensor([1.0, 1.0, 1.0, 9.0]) / 12)
    assert int(prior.updates) == 2 and prior.table().shape == (2, 4)
    assert prior.parameter_bits == 32 * 3 * 2
    assert set(prior.state_dict()) == {"probs", "updates"}  # saved with the model


def test_the_fitted_prior_minimises_the_rate_of_the_counts_it_was_fitted_to():
    """The update's fixed point is the frequency table, the minimiser of expected -log2 p."""
    counts = torch.tensor([[50.0, 30.0, 15.0, 5.0]])
    prior = SymbolPrior((1,), levels=4, decay=0.0, smoothing=1e-9)
    prior.update(counts)
    best = float(-(counts * prior.log2p()).sum())
    for _ in range(20):
        other = torch.softmax(torch.log(prior.probs) + 0.1 * torch.randn(1, 4), -1)
        assert float(-(counts * torch.log2(other)).sum()) >= best - 1e-6


@pytest.mark.parametrize("kw", [{"decay": 1.0}, {"decay": -0.1}, {"smoothing": 0.0}])
def test_prior_rejects_bad_settings(kw):
    with pytest.raises(ValueError):
        SymbolPrior((3,), 4, **kw)
