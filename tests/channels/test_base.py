"""The channel base classes (``dcomm.channels.base``): the defaults a new channel inherits from
``Channel`` and ``SymbolChannel``, the exact straight-through helper, the unit-interval check."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest
import torch

from dcomm.channels import (Channel, RealValued, SymbolChannel, Transmission, check_unit_interval, check_wire_methods,
                            straight_through)
from dcomm.bits.framed import decode_stream, encode_stream


@dataclass
class RoundConfig:
    name: str = "round"
    levels: int = 5
    scale: float = 1.0


class Round(SymbolChannel):
    """A minimal symbol channel: plain rounding of z to levels - 1 steps."""

    input_kind = "unit"

    def __init__(self, levels: int = 5, scale: float = 1.0) -> None:
        super().__init__()
        self.levels, self.scale = levels, scale

    def forward(self, u, eps=None):
        k = torch.round(u.detach() * (self.levels - 1)).long()
        return Transmission(value=straight_through(u, k.float() / (self.levels - 1)), symbols=k)


class Identity(RealValued, Channel):
    def forward(self, u, eps=None):
        return Transmission(value=u)

    def payload_bits(self, t):
        return t.value.new_full(t.value.shape, 32.0)


def test_from_config_passes_every_field_but_the_name():
    ch = Round.from_config(RoundConfig(levels=9, scale=0.5))
    assert (ch.levels, ch.scale) == (9, 0.5)


def test_symbol_channel_wire_and_payload():
    ch = Round(levels=9)
    z = torch.rand(4, 6, generator=torch.Generator().manual_seed(0))
    t = ch(z)
    assert ch.alphabet_size == 9
    data = ch.compress(t.sent)
    assert data == encode_stream(t.symbols, 9)  # the Elias-gamma stream of dcomm.bits.framed
    assert torch.equal(ch.decompress(data, 24), t.symbols.reshape(-1))
    assert ch.wire_bits(t.sent) == 8 * len(data)
    # payload: floor(log2(k + 1)) bits per element
    assert torch.equal(ch.payload_bits(t), torch.floor(torch.log2(t.symbols.double() + 1)).float())
    with pytest.raises(ValueError, match="stream of 24 symbols at 9 levels, expected 24 at 8"):
        Round(levels=8).decompress(data, 24)
    with pytest.raises(ValueError, match="expected 25 at 9"):
        ch.decompress(data, 25)
    assert decode_stream(data)[1] == 9


def test_channel_defaults():
    ch = Identity()
    u = torch.randn(3, 4)
    t = ch(u)
    assert (ch.input_kind, ch.differentiable, ch.alphabet_size, ch.fixed_length) == ("real", True, None, None)
    assert ch.input_size(7) == 7 and ch.message_shape(u) == u.shape and ch.unit_to_input(u) is u
    assert ch.shared_noise(torch.Size((3, 4)), u.device) is None
    assert torch.equal(ch.expected_bits(u), torch.full((3, 4), 32.0))  # payload of one use by default
    assert torch.equal(ch.penalty(u), torch.zeros(3, 4))
    assert ch.compress(t.sent) == np.asarray(u.numpy(), dtype=">f4").tobytes()
    assert ch.wire_bits(t.sent) == 3 * 4 * 32
    assert ch.get_state() == {} and ch.label() == "Identity"  # no registry name: the class name
    ch.set_state({})
    with pytest.raises(ValueError, match=r"Identity keeps no state, got \['noise_step'\]"):
        ch.set_state({"noise_step": 1})


def test_a_channel_that_does_not_say_how_it_crosses_the_wire_is_refused():
    """No quiet defaults: a Channel without compress/decompress/receive/framed_format would report a
    wrong framed figure (float32 of its symbols) or rebuild wrong values."""
    class Silent(Channel):
        def forward(self, u, eps=None):
            return Transmission(value=u, symbols=u.long())

        def payload_bits(self, t):
            return t.value.new_zeros(t.value.shape)

    with pytest.raises(TypeError, match="channel Silent must define compress, decompress, receive, framed_format"):
        check_wire_methods(Silent)
    with pytest.raises(NotImplementedError, match="Silent must implement compress"):
        Silent().wire_bits(torch.zeros(2))
    check_wire_methods(Identity)
    check_wire_methods(Round)
    assert Identity.framed_format == "big-endian float32, no header"
    assert "Elias-gamma" in Round.framed_format


def test_wire_bits_checks_the_round_trip():
    class Lossy(Identity):
        def compress(self, sent):
            return np.asarray(sent.numpy(), dtype=">f2").tobytes()  # half precision: not what was sent

        def decompress(self, data, count):
            return torch.from_numpy(np.frombuffer(data, dtype=">f2").astype(np.float32))

    with pytest.raises(RuntimeError, match="Lossy: wire round trip failed"):
        Lossy().wire_bits(torch.tensor([0.1, 0.2]))


def test_straight_through_is_the_value_forward_and_the_identity_backward():
    u = torch.tensor([0.12, 0.49, 0.51, 0.9], requires_grad=True)
    value = torch.round(u.detach() * 3) / 3
    out = straight_through(u, value)
    assert torch.equal(out, value)  # bit for bit, no u - u.detach() arithmetic
    w = torch.tensor([1.0, -2.0, 3.0, 0.5])
    (out * w).sum().backward()
    assert torch.equal(u.grad, w)


def test_check_unit_interval():
    check_unit_interval(torch.tensor([0.0, 0.5, 1.0]))
    check_unit_interval(torch.tensor([]))
    for bad in ([1.5], [-0.01, 0.5], [float("nan")]):
        with pytest.raises(ValueError, match=r"z must lie in \[0, 1\] \(apply a sigmoid in the sender\)"):
            check_unit_interval(torch.tensor(bad))
    with pytest.raises(ValueError, match=r"^u must lie .* got range \[-1, 2\]$"):
        check_unit_interval(torch.tensor([-1.0, 2.0]), "u")


def test_a_long_symbol_stream_counts_the_bytes_compress_would_write(monkeypatch):
    """Beyond ``ROUND_TRIP_ELEMENTS`` a symbol channel's framed bits come from its code lengths, exact:
    equal to the bytes of the whole stream."""
    from dcomm.channels import DiscreteChannel, base

    k = torch.randint(0, 16, (400, 7), generator=torch.Generator().manual_seed(2))
    ch = DiscreteChannel(16)
    full = 8 * len(ch.compress(k))
    monkeypatch.setattr(base, "ROUND_TRIP_ELEMENTS", 100)
    assert ch.wire_bits(k) == full
