"""The real-valued channel (32-bit floats) and the none channel (no messages, 0 bits)."""

from __future__ import annotations

import struct

import pytest
import torch

from dcomm.channels import NoneChannel, RealChannel
from dcomm.channels.real import FLOAT_BITS


# -- real / none -------------------------------------------------------------------------------
def test_real_channel_is_identity_with_unit_gradient() -> None:
    torch.manual_seed(0)
    ch = RealChannel()
    u = torch.randn(6, 5, requires_grad=True)
    t = ch(u)
    assert torch.equal(t.value, u) and t.symbols is None and t.log_prob is None
    w = torch.randn(6, 5)
    (t.value * w).sum().backward()
    assert torch.equal(u.grad, w)
    assert FLOAT_BITS == 32
    assert torch.equal(ch.payload_bits(t), torch.full((6, 5), 32.0))
    assert torch.equal(ch.expected_bits(u), torch.full((6, 5), 32.0))
    assert torch.equal(ch.penalty(u), torch.zeros(6, 5))


def test_none_channel_sends_nothing() -> None:
    ch = NoneChannel()
    u = torch.randn(4, 3, requires_grad=True)
    t = ch(u)
    assert torch.equal(t.value, torch.zeros(4, 3))
    assert not t.value.requires_grad and t.value.grad_fn is None
    assert torch.equal(ch.payload_bits(t), torch.zeros(4, 3))
    assert torch.equal(ch.expected_bits(u), torch.zeros(4, 3))
    assert ch.differentiable is False


def test_real_wire_is_big_endian_float32() -> None:
    ch = RealChannel()
    x = torch.tensor([[1.0, -2.5], [float("inf"), 3.0e-38]])
    data = ch.compress(x)
    assert data == struct.pack(">4f", *x.reshape(-1).tolist())
    assert data[:8] == bytes.fromhex("3f800000c0200000")
    assert torch.equal(ch.decompress(data, 4), x.reshape(-1))
    assert ch.wire_bits(x) == 4 * FLOAT_BITS
    with pytest.raises(ValueError, match="expected 5 floats, got 4"):
        ch.decompress(data, 5)
    assert (ch.alphabet_size, ch.label(), ch.input_kind, ch.differentiable) == (None, "real", "real", True)


def test_none_wire_is_empty() -> None:
    ch = NoneChannel()
    t = ch(torch.randn(3, 4))
    assert ch.compress(t.sent) == b"" and ch.wire_bits(t.sent) == 0
    assert torch.equal(ch.decompress(b"", 12), torch.zeros(12))
    with pytest.raises(ValueError, match="sends nothing, got 1 bytes"):
        ch.decompress(b"x", 12)
    assert (ch.alphabet_size, ch.label(), t.symbols, t.eps) == (None, "none", None, None)
