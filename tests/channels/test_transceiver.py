"""The sender/receiver codec (``dcomm.channels.transceiver.Transceiver``) against its formulas, for each channel input kind:

    bounded channels:   z = sigmoid(g_s a + g_b b),  u = channel.unit_to_input(z),  r(zhat) = g_r (zhat - o)
    real-valued:        u = a, read as is
    logit, raw:         u = a (the logits themselves, channel.input_size(n) of them)
"""

from __future__ import annotations

import pytest
import torch

from dcomm.channels import BernoulliChannel, DiscreteChannel, GumbelChannel, NoneChannel, RealChannel
from dcomm.channels.transceiver import Transceiver

N = 5


def pre(width: int, seed: int = 0) -> torch.Tensor:
    return 3 * torch.randn(7, 2, width, generator=torch.Generator().manual_seed(seed))


def test_unit_channel_encode_is_the_gained_sigmoid_with_bias():
    codec = Transceiver(DiscreteChannel(16), sender_gain=10.0, bias_shape=(2, N), bias_gain=20.0, bias_init=-3.0)
    assert codec.sender_width(N) == N and not codec.raw
    # the stored bias is bias_init / bias_gain, so that g_b b starts at bias_init
    assert torch.equal(codec.bias.data, torch.full((2, N), -3.0 / 20.0))
    with torch.no_grad():
        codec.bias.copy_(torch.randn(2, N, generator=torch.Generator().manual_seed(1)))
    a = pre(N)
    u, own = codec.encode(a)
    z = torch.sigmoid(10.0 * a + 20.0 * codec.bias)
    torch.testing.assert_close(u, z, rtol=0, atol=1e-7)
    assert torch.equal(u, own)  # the unit channel's input is z itself, and the sender reads z
    assert bool(((u >= 0) & (u <= 1)).all())


def test_unit_channel_encode_gradient_is_the_sigmoid_slope():
    codec = Transceiver(DiscreteChannel(4), sender_gain=2.5)
    a = pre(N).requires_grad_()
    u, _ = codec.encode(a)
    u.sum().backward()
    z = torch.sigmoid(2.5 * a.detach())
    torch.testing.assert_close(a.grad, 2.5 * z * (1 - z))


@pytest.mark.parametrize("gain, offset", [(1.0, 0.0), (4.0, 0.5), (2.0, 0.25)])
def test_bounded_decode_centres_and_scales(gain, offset):
    codec = Transceiver(DiscreteChannel(8), receiver_gain=gain, receiver_offset=offset)
    v = torch.rand(9, N)
    out = codec.decode(v)
    assert torch.equal(out, gain * (v - offset))
    if (gain, offset) == (1.0, 0.0):
        assert out is v  # nothing to do: the value itself, no copy


def test_gumbel_from_unit_logits_peak_at_z():
    ch = GumbelChannel(6)
    codec = Transceiver(ch, sender_gain=1.0)  # logits="from_unit": one pre-activation per element
    assert codec.sender_width(N) == N and not codec.raw
    a = pre(N)
    u, own = codec.encode(a)
    z = torch.sigmoid(a)
    assert torch.equal(own, z)
    assert u.shape == (7, 2, N * 6)
    torch.testing.assert_close(u, ch.unit_to_input(z), rtol=0, atol=0)
    grid = torch.linspace(0, 1, 6)
    torch.testing.assert_close(u.view(7, 2, N, 6), -0.5 * ((z.unsqueeze(-1) - grid) * 5) ** 2)
    # the receiver reads the level value with the bounded decode
    codec_r = Transceiver(ch, receiver_gain=4.0, receiver_offset=0.5)
    v = ch(u).value
    assert torch.equal(codec_r.decode(v), 4.0 * (v - 0.5))


@pytest.mark.parametrize("channel, width", [(GumbelChannel(6), N * 6), (BernoulliChannel(N), N)])
def test_raw_logits_pass_through(channel, width):
    codec = Transceiver(channel, sender_gain=3.0, bias_shape=(2, width), bias_init=1.0, logits="raw")
    assert codec.raw and codec.sender_width(N) == channel.input_size(N) == width
    a = pre(width)
    u, own = codec.encode(a)
    assert u is a and own is a  # no gain, no bias, no sigmoid: the pre-activations are the logits
    v = torch.rand(3, N)
    assert torch.equal(codec.decode(v), v)  # the default receiver: gain 1, offset 0


@pytest.mark.parametrize("channel", [RealChannel(), NoneChannel()])
def test_real_valued_channels_ignore_the_codec_parameters(channel):
    codec = Transceiver(channel, sender_gain=10.0, bias_shape=(2, N), bias_gain=20.0, bias_init=2.0,
                  receiver_gain=4.0, receiver_offset=0.5)
    assert codec.raw and codec.sender_width(N) == N
    a = pre(N)
    u, own = codec.encode(a)
    assert u is a and own is a
    v = torch.randn(3, N)
    assert codec.decode(v) is v


def test_raw_and_from_unit_differ_only_for_logit_channels():
    for ch in (DiscreteChannel(4), RealChannel()):
        assert Transceiver(ch, logits="raw").raw == Transceiver(ch).raw == (ch.input_kind == "real")
    g = GumbelChannel(4)
    assert Transceiver(g, logits="raw").raw and not Transceiver(g).raw
    assert Transceiver(g, logits="raw").sender_width(3) == 12 and Transceiver(g).sender_width(3) == 3


def test_bad_logits_mode_raises():
    with pytest.raises(ValueError, match="logits must be 'from_unit' or 'raw', got 'soft'"):
        Transceiver(GumbelChannel(4), logits="soft")  # type: ignore[arg-type]


def test_without_bias_shape_there_is_no_parameter():
    codec = Transceiver(DiscreteChannel(4), sender_gain=2.0)
    assert codec.bias is None and list(codec.parameters()) == []
    a = pre(N)
    torch.testing.assert_close(codec.encode(a)[0], torch.sigmoid(2.0 * a))
