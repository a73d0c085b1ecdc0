"""Real, None, Bernoulli (RCL) and Gumbel channels, and the channel registry."""

from __future__ import annotations

import math

import pytest
import torch
import torch.nn.functional as F
from scipy.stats import chisquare

from dcomm.channels import (
    CHANNELS,
    BernoulliChannel,
    DiscreteChannel,
    GumbelChannel,
    NoneChannel,
    RealChannel,
    build_channel,
)
from dcomm.channels.bernoulli import BernoulliChannelConfig
from dcomm.channels.discrete import DiscreteChannelConfig
from dcomm.channels.gumbel import GumbelChannelConfig
from dcomm.channels.real import FLOAT_BITS, NoneChannelConfig, RealChannelConfig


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


# -- Bernoulli ---------------------------------------------------------------------------------
def test_bernoulli_symbols_log_prob_and_gradient() -> None:
    torch.manual_seed(1)
    ch = BernoulliChannel(bits=12)
    u = (3 * torch.randn(256, 12)).requires_grad_()
    t = ch(u)
    b = t.symbols
    assert b.dtype == torch.int64 and set(b.unique().tolist()) <= {0, 1}
    assert torch.equal(t.value, b.float())
    assert not t.value.requires_grad  # no gradient crosses the channel through the value
    # log-likelihood by hand: b log s(u) + (1 - b) log(1 - s(u)), summed over the message
    s = torch.sigmoid(u.detach().double())
    hand = (b * torch.log(s) + (1 - b) * torch.log1p(-s)).sum(-1)
    assert t.log_prob.shape == (256,)
    assert torch.allclose(t.log_prob.double(), hand, atol=1e-5)
    assert t.log_prob.requires_grad
    t.log_prob.sum().backward()
    # d log p / d u = b - sigmoid(u): the score function REINFORCE needs
    assert torch.allclose(u.grad, (b.float() - torch.sigmoid(u.detach())), atol=1e-6)
    assert torch.equal(ch.payload_bits(t), torch.ones(256, 12))
    assert torch.equal(ch.expected_bits(u), torch.ones(256, 12))


def test_bernoulli_frequencies_match_sigmoid() -> None:
    torch.manual_seed(2)
    logits = torch.tensor([-3.0, -1.0, -0.2, 0.0, 0.7, 2.5])
    n = 200_000
    bits = BernoulliChannel(6)(logits.expand(n, 6)).value.double()
    p = torch.sigmoid(logits.double())
    se = torch.sqrt(p * (1 - p) / n)
    assert torch.all((bits.mean(0) - p).abs() <= 4 * se)
    # a wrong link (probabilities sigmoid(u / 2)) is far outside that error
    assert torch.any((bits.mean(0) - torch.sigmoid(logits.double() / 2)).abs() > 20 * se)


def test_bernoulli_replay_from_stored_bits() -> None:
    torch.manual_seed(3)
    ch = BernoulliChannel(8)
    u = torch.randn(50, 8)
    t = ch(u)
    r = ch(u, eps=t.eps)
    assert torch.equal(r.symbols, t.symbols)
    assert torch.equal(r.log_prob, t.log_prob)
    # the same bits under new logits: the log-prob the policy gradient re-evaluates
    u2 = torch.randn(50, 8)
    r2 = ch(u2, eps=t.eps)
    s = torch.sigmoid(u2.double())
    b = t.symbols.double()
    assert torch.allclose(r2.log_prob.double(), (b * s.log() + (1 - b) * (-s).log1p()).sum(-1), atol=1e-5)
    with pytest.raises(ValueError):
        BernoulliChannel(0)


# -- Gumbel ------------------------------------------------------------------------------------
CODE_LEN = [0, 1, 1, 2, 2, 2, 2, 3]  # floor(log2(k + 1)) for k = 0..7


def test_gumbel_shapes_grid_and_gradient() -> None:
    torch.manual_seed(4)
    M, n = 5, 3
    ch = GumbelChannel(levels=M, temperature=0.7)
    assert ch.input_size(n) == n * M
    u = torch.randn(32, n * M, requires_grad=True)
    t = ch(u)
    assert t.value.shape == (32, n) and t.symbols.shape == (32, n) and t.eps.shape == (32, n, M)
    # value on the grid k / (M - 1), and k = argmax(logits + g)
    assert torch.allclose(t.value, t.symbols.float() / (M - 1), atol=1e-6)
    assert torch.equal(t.symbols, (u.detach().view(32, n, M) + t.eps).argmax(-1))
    # straight-through: the gradient is that of the relaxed sample softmax((l + g) / tau)
    w = torch.randn(32, n)
    (t.value * w).sum().backward()
    assert u.grad is not None and float(u.grad.abs().sum()) > 0
    v = u.detach().clone().requires_grad_()
    soft = F.softmax((v.view(32, n, M) + t.eps) / 0.7, -1)
    ((soft * torch.linspace(0, 1, M)).sum(-1) * w).sum().backward()
    assert torch.allclose(u.grad, v.grad, atol=1e-6)
    # replay with the stored Gumbel noise
    r = ch(u.detach(), eps=t.eps)
    assert torch.equal(r.symbols, t.symbols) and torch.equal(r.value, t.value.detach())
    with pytest.raises(ValueError):
        ch(torch.randn(2, n * M + 1))
    for bad in ({"levels": 1}, {"levels": 4, "temperature": 0.0}, {"levels": 4, "temperature": -1.0}):
        with pytest.raises(ValueError):
            GumbelChannel(**bad)


def test_gumbel_frequencies_match_softmax() -> None:
    torch.manual_seed(5)
    M = 6
    logits = torch.tensor([1.5, -0.5, 0.0, 0.3, -2.0, 0.8])
    n = 200_000
    k = GumbelChannel(M)(logits.expand(n, M)).symbols[:, 0]
    counts = torch.bincount(k, minlength=M).double()
    p = F.softmax(logits.double(), -1)
    assert chisquare(counts.numpy(), (n * p).numpy()).pvalue > 1e-3
    # and the test rejects the wrong distribution softmax(logits / 2)
    q = F.softmax(logits.double() / 2, -1)
    assert chisquare(counts.numpy(), (n * q).numpy()).pvalue < 1e-12


def test_gumbel_penalty_and_expected_bits() -> None:
    torch.manual_seed(6)
    M, n = 8, 4
    ch = GumbelChannel(M)
    u = torch.randn(3, n * M, requires_grad=True)
    p = F.softmax(u.detach().view(3, n, M), -1)
    hand = (p * torch.tensor(CODE_LEN, dtype=torch.float32)).sum(-1)
    pen = ch.penalty(u)
    assert pen.shape == (3, n)
    assert torch.allclose(pen, hand, atol=1e-6)
    assert torch.allclose(ch.expected_bits(u), hand, atol=1e-6)
    assert not ch.expected_bits(u).requires_grad
    pen.sum().backward()
    assert u.grad is not None and torch.isfinite(u.grad).all() and float(u.grad.abs().sum()) > 0
    # d E[L] / d l_j = p_j (L_j - E[L])
    L = torch.tensor(CODE_LEN, dtype=torch.float32)
    assert torch.allclose(u.grad.view(3, n, M), p * (L - hand.unsqueeze(-1)), atol=1e-6)
    # expected_bits matches a Monte Carlo of the payload actually spent
    logits = u.detach()[:1]
    reps = 100_000
    t = ch(logits.expand(reps, n * M))
    bits = ch.payload_bits(t).double()
    assert torch.equal(bits, torch.tensor(CODE_LEN, dtype=torch.float64)[t.symbols])
    se = bits.std(0) / math.sqrt(reps)
    assert torch.all((bits.mean(0) - ch.expected_bits(logits)[0].double()).abs() <= 4 * se + 1e-6)


# -- registry ----------------------------------------------------------------------------------
def test_build_channel_known_names() -> None:
    cfgs = [
        (RealChannelConfig("real"), RealChannel),
        (NoneChannelConfig("none"), NoneChannel),
        (DiscreteChannelConfig("discrete", 8, "shared", "clamp", 3), DiscreteChannel),
        (BernoulliChannelConfig("bernoulli", 10), BernoulliChannel),
        (GumbelChannelConfig("gumbel", 4, 0.5), GumbelChannel),
    ]
    for cfg, cls in cfgs:
        ch = build_channel(cfg)
        assert type(ch) is cls
    d = build_channel(cfgs[2][0])
    assert (d.levels, d.dither, d.out_of_range, d.noise.seed) == (8, "shared", "clamp", 3)
    g = build_channel(cfgs[4][0])
    assert (g.levels, g.temperature) == (4, 0.5)
    assert build_channel(cfgs[3][0]).bits == 10


def test_build_channel_unknown_name() -> None:
    for bad in (RealChannelConfig("rael"), object()):
        with pytest.raises(ValueError) as info:
            build_channel(bad)
        msg = str(info.value)
        for name in CHANNELS:
            assert name in msg
    assert set(CHANNELS) == {"real", "discrete", "bernoulli", "gumbel", "none"}
