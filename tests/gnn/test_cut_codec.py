"""dcomm/gnn/cut_codec.py: a layer's cut-link payloads as the channel's own streams (or fixed-width), and back."""

from __future__ import annotations

import pytest
import torch

from dcomm.bits.ans import HEADER_BITS as ANS_HEADER_BITS
from dcomm.bits.framed import HEADER_BITS as FRAMED_HEADER_BITS
from dcomm.bits.priors import SymbolPrior
from dcomm.channels import DiscreteChannel, RealChannel
from dcomm.gnn.cut_codec import CutCodec, pack, read_size, size_bytes, unpack, wire_dtype


def test_packed_symbols_take_the_smallest_type_and_come_back():
    for levels, dtype in ((4, torch.uint8), (256, torch.uint8), (1000, torch.int16), (1 << 16, torch.int32)):
        channel = DiscreteChannel(levels)
        k = torch.randint(levels, (5, 3))
        data = pack(channel, k)
        assert wire_dtype(channel) == dtype and data.dtype == torch.uint8
        assert data.numel() == 15 * torch.empty(0, dtype=dtype).element_size()
        assert torch.equal(unpack(channel, data, (5, 3)), k)
    values = torch.randn(4, 2)
    assert pack(RealChannel(), values).numel() == 32 and torch.equal(unpack(RealChannel(), pack(RealChannel(), values),
                                                                             (4, 2)), values)


def _skewed(levels: int, count: int = 300) -> tuple[torch.Tensor, SymbolPrior]:
    """Symbols ``(count, 2, 3)`` that are mostly 0, and a prior fitted to them."""
    g = torch.Generator().manual_seed(0)
    k = torch.where(torch.rand(count, 2, 3, generator=g) < 0.9, 0, torch.randint(levels, (count, 2, 3), generator=g))
    prior = SymbolPrior((2, 3), levels, decay=0.0)
    prior.fit_counts(torch.nn.functional.one_hot(k, levels).sum(0).double())
    return k, prior


@pytest.mark.parametrize("levels", [4, 16])
def test_coded_symbols_are_the_channels_entropy_stream_under_the_prior(levels):
    channel = DiscreteChannel(levels)
    k, prior = _skewed(levels)
    codec = CutCodec(channel, prior)
    assert (codec.kind, codec.sized) == ("entropy", True)
    data = codec.encode(k, None)
    assert data.dtype == torch.uint8
    assert data.numpy().tobytes() == channel.entropy_compress(k, prior.table())  # the stream itself, header and all
    assert 8 * data.numel() == channel.coded_bits(k, prior.table()) >= ANS_HEADER_BITS
    assert data.numel() < pack(channel, k).numel()  # mostly zeros: well under a byte a symbol
    assert torch.equal(codec.decode(data, (300, 2, 3), None), k)


def test_symbols_without_a_prior_are_the_framed_stream():
    channel = DiscreteChannel(4)
    k, _ = _skewed(4)
    codec = CutCodec(channel, None)
    assert (codec.kind, codec.sized) == ("framed", True)
    data = codec.encode(k, None)
    assert data.numpy().tobytes() == channel.compress(k) and 8 * data.numel() == channel.wire_bits(k)
    assert 8 * data.numel() >= FRAMED_HEADER_BITS
    assert torch.equal(codec.decode(data, (300, 2, 3), None), k)


def test_real_values_are_their_float32_stream_of_a_size_both_ends_know():
    channel = RealChannel()
    values = torch.randn(7, 2, 3)
    codec = CutCodec(channel, None)
    assert (codec.kind, codec.sized, codec.size(42)) == ("framed", False, 168)
    data = codec.encode(values, None)
    assert data.numpy().tobytes() == channel.compress(values) and data.numel() == 168
    assert torch.equal(codec.decode(data, (7, 2, 3), None), values)


def test_fixed_is_a_byte_a_symbol_whatever_the_prior():
    channel = DiscreteChannel(16)
    k, prior = _skewed(16)
    codec = CutCodec(channel, prior, "fixed")
    assert (codec.kind, codec.sized, codec.size(k.numel())) == ("fixed", False, k.numel())
    assert torch.equal(codec.encode(k, None), pack(channel, k))
    assert torch.equal(codec.decode(codec.encode(k, None), (300, 2, 3), None), k)


def test_sizes_round_trip_and_a_bad_wire_is_one_line():
    assert read_size(size_bytes(123456)) == 123456 and size_bytes(5).numel() == 4
    with pytest.raises(ValueError, match="train.wire must be one of coded, fixed; got 'zip'"):
        CutCodec(RealChannel(), None, "zip")
