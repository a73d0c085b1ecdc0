"""The RCL baseline: Bernoulli bits from sigmoid logits, trained through the message log-probability."""

from __future__ import annotations

import pytest
import torch

from dcomm.channels import BernoulliChannel
from dcomm.channels.bernoulli import BernoulliChannelConfig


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
    for bad in (0, -1, 2.0, True):
        with pytest.raises(ValueError, match=rf"^channel.bits must be an integer >= 1, got {bad!r}$"):
            BernoulliChannel(bad)  # type: ignore[arg-type]
        with pytest.raises(ValueError, match=rf"^channel.bits must be an integer >= 1, got {bad!r}$"):
            BernoulliChannelConfig(bits=bad)  # type: ignore[arg-type]


def test_bernoulli_imposes_its_length_and_sends_bits() -> None:
    ch = BernoulliChannel.from_config(BernoulliChannelConfig(bits=10))
    assert (ch.bits, ch.fixed_length, ch.alphabet_size, ch.input_kind, ch.differentiable) == (10, 10, 2, "logit", False)
    assert ch.label() == "RCL 10 bits"
    t = ch(torch.randn(7, 10))
    data = ch.compress(t.sent)
    assert torch.equal(ch.decompress(data, 70), t.symbols.reshape(-1))
    with pytest.raises(ValueError, match="stream of 70 symbols at 2 levels, expected 71 at 2"):
        ch.decompress(data, 71)
