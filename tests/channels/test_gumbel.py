"""The straight-through Gumbel-softmax channel: sampling, exact level values, relaxed gradient, penalty."""

from __future__ import annotations

import math

import pytest
import torch
import torch.nn.functional as F
from scipy.stats import chisquare

from dcomm.channels import GumbelChannel
from dcomm.channels.gumbel import GumbelChannelConfig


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
    # value on the grid k / (M - 1), exactly (the straight-through value is the level itself), and
    # k = argmax(logits + g)
    assert torch.equal(t.value, ch.grid[t.symbols])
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


def test_gumbel_value_is_exactly_the_level_and_has_the_relaxed_gradient() -> None:
    """Straight-through is exact (a redesign): the value is grid[k] bit for bit, so no real-valued
    side channel leaks through ``soft - soft.detach()``; the gradient is still the relaxed one."""
    torch.manual_seed(7)
    ch = GumbelChannel(levels=16, temperature=0.5)
    u = torch.randn(64, 3 * 16, requires_grad=True)
    t = ch(u)
    assert torch.equal(t.value, ch.grid[t.symbols])
    assert torch.isin(t.value, ch.grid).all()
    t.value.sum().backward()
    assert float(u.grad.abs().sum()) > 0


def test_gumbel_unit_to_input_peaks_at_the_nearest_level() -> None:
    M = 5
    ch = GumbelChannel(M)
    z = torch.tensor([[0.0, 0.1, 0.26, 0.5, 0.99]])
    logits = ch.unit_to_input(z)
    assert logits.shape == (1, 5 * M)
    view = logits.view(1, 5, M)
    assert view.argmax(-1).tolist() == [[0, 0, 1, 2, 4]]  # the level nearest z (step 1/4)
    grid = torch.linspace(0, 1, M)
    torch.testing.assert_close(view, -0.5 * ((z.unsqueeze(-1) - grid) * (M - 1)) ** 2)


def test_gumbel_config_and_label() -> None:
    ch = GumbelChannel.from_config(GumbelChannelConfig(levels=6, temperature=0.25))
    assert (ch.levels, ch.temperature, ch.alphabet_size, ch.label()) == (6, 0.25, 6, "Gumbel M=6")
    assert ch.input_kind == "logit" and ch.differentiable and ch.fixed_length is None
    with pytest.raises(ValueError, match=r"^channel.levels must be an integer >= 2, got 1$"):
        GumbelChannel(1)
    with pytest.raises(ValueError, match=r"^channel.temperature must be a finite float > 0, got 0.0$"):
        GumbelChannel(4, 0.0)
