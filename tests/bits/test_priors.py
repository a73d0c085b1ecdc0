"""dcomm.bits.priors: the factorized prior (its update rule, the rate's minimiser) and the dither-conditioned
prior (a constant element is free wherever it sits, tables are distributions that match the rate,
the coded stream tracks the rate), the side prior (one such density per bucket of the receiver's own
value: one bucket is the dithered prior, an informative context lowers the rate), and build_prior's rules."""

from __future__ import annotations

import pytest
import torch

from dcomm.channels import DiscreteChannel, GumbelChannel, RealChannel
from dcomm.bits.ans import information_bits, stream_bits
from dcomm.bits.priors import DitherPrior, SideDitherPrior, SymbolPrior, build_prior


def test_prior_update_is_the_smoothed_frequency_then_an_average():
    prior = SymbolPrior((2,), levels=4, decay=0.5, smoothing=1.0)
    assert torch.allclose(prior.probs, torch.full((2, 4), 0.25))
    first = torch.tensor([[6.0, 2.0, 0.0, 0.0], [0.0, 0.0, 0.0, 8.0]])
    prior.fit_counts(first)
    assert torch.allclose(prior.probs[0], torch.tensor([7.0, 3.0, 1.0, 1.0]) / 12)
    prior.fit_counts(torch.tensor([[0.0, 0.0, 0.0, 8.0]] * 2))
    assert torch.allclose(prior.probs[0], 0.5 * torch.tensor([7.0, 3.0, 1.0, 1.0]) / 12
                          + 0.5 * torch.tensor([1.0, 1.0, 1.0, 9.0]) / 12)
    assert int(prior.updates) == 2 and prior.table().shape == (2, 4)
    assert prior.parameter_bits == 32 * 3 * 2
    assert set(prior.state_dict()) == {"probs", "updates"}  # saved with the model


def test_the_fitted_prior_minimises_the_rate_of_the_counts_it_was_fitted_to():
    """The update's fixed point is the frequency table, the minimiser of expected -log2 p."""
    counts = torch.tensor([[50.0, 30.0, 15.0, 5.0]])
    prior = SymbolPrior((1,), levels=4, decay=0.0, smoothing=1e-9)
    prior.fit_counts(counts)
    best = float(-(counts * prior.log2p()).sum())
    for _ in range(20):
        other = torch.softmax(torch.log(prior.probs) + 0.1 * torch.randn(1, 4), -1)
        assert float(-(counts * torch.log2(other)).sum()) >= best - 1e-6


@pytest.mark.parametrize("kw", [{"decay": 1.0}, {"decay": -0.1}, {"smoothing": 0.0}])
def test_prior_rejects_bad_settings(kw):
    with pytest.raises(ValueError):
        SymbolPrior((3,), 4, **kw)
    with pytest.raises(ValueError):
        DitherPrior((3,), 4, 1 / 3, **kw)


def _fitted_dither_prior(z: torch.Tensor, levels: int = 16) -> tuple[DiscreteChannel, DitherPrior]:
    ch = DiscreteChannel(levels)
    prior = DitherPrior((z.shape[1],), levels, ch.step, decay=0.0)
    prior.update(ch, z)
    return ch, prior


def test_dither_prior_codes_a_constant_element_nearly_free_anywhere_and_spread_ones_near_log2_m():
    torch.manual_seed(0)
    n = 20000
    z = torch.stack([torch.full((n,), 0.37), torch.full((n,), 0.81), torch.rand(n)], 1)
    ch, prior = _fitted_dither_prior(z)
    t = ch(z)
    rate = prior.rate(ch, z, t.value).mean(0)
    assert float(rate[0]) < 0.1 and float(rate[1]) < 0.1  # between levels too: the dither is known
    assert 3.8 < float(rate[2]) < 4.0  # uniform z: about log2(16) bits
    factorized = SymbolPrior((3,), 16, decay=0.0)
    factorized.update(ch, z)
    assert float(factorized.rate(ch, z, t.value).mean(0)[0]) > 0.9  # 0.37 * 15 = 5.55: a coin flip


def test_dither_prior_tables_are_distributions_whose_sent_symbol_has_the_rate():
    torch.manual_seed(1)
    z = (0.5 + 0.1 * torch.randn(4000, 2)).clamp(0, 1)
    ch, prior = _fitted_dither_prior(z, levels=8)
    t = ch(z)
    tables = prior.tables(t.eps)
    assert tables.shape == (4000, 2, 8)
    assert torch.allclose(tables.sum(-1), torch.ones(4000, 2, dtype=tables.dtype))
    picked = -torch.log2(tables.gather(-1, t.symbols.unsqueeze(-1)).squeeze(-1))
    assert torch.allclose(picked.float(), prior.rate(ch, z, t.value), atol=1e-4)
    bits = stream_bits(t.symbols, tables)
    info = information_bits(t.symbols, tables)
    assert info <= bits <= 1.01 * info + 23 * 8 + 64


def test_dither_prior_rate_pulls_a_sender_towards_its_mode():
    """The gradient through the straight-through reconstruction moves z where the cell holds more mass."""
    torch.manual_seed(2)
    z0 = (0.3 + 0.02 * torch.randn(5000, 1)).clamp(0, 1)
    ch, prior = _fitted_dither_prior(z0)
    z = torch.full((5000, 1), 0.4, requires_grad=True)  # off the mode
    prior.rate(ch, z, ch(z).value).mean().backward()
    assert float(z.grad.mean()) > 0  # descending the rate lowers z, towards 0.3


def test_a_side_prior_of_one_context_is_the_dither_prior():
    torch.manual_seed(3)
    z, context = torch.rand(3000, 2, 3), torch.rand(3000, 2, 3)
    ch = DiscreteChannel(8)
    plain, side = DitherPrior((2, 3), 8, ch.step, decay=0.5), SideDitherPrior((2, 3), 8, ch.step, decay=0.5, contexts=1)
    for _ in range(2):
        plain.update(ch, z)
        side.update(ch, z, context)
    t = ch(z)
    assert torch.equal(side.density[0], plain.density)
    assert torch.equal(side.rate(ch, z, t.value, context), plain.rate(ch, z, t.value))
    assert torch.equal(side.tables(t.eps, context), plain.tables(t.eps))
    assert side.parameter_bits == plain.parameter_bits


def test_a_side_prior_codes_what_the_receiver_can_guess_cheaply_and_its_tables_match_its_rate():
    """z is the receiver's own value plus a little noise: given the context, each element's density is
    narrow, so the rate falls far below the context-free prior's; the tables stay distributions whose
    sent symbol has the rate, the stream tracks it, and no gradient reaches the context."""
    torch.manual_seed(4)
    context = torch.rand(20000, 2)
    z = (context + 0.02 * torch.randn(20000, 2)).clamp(0, 1).requires_grad_()
    ch = DiscreteChannel(16)
    side, plain = SideDitherPrior((2,), 16, ch.step, decay=0.0, contexts=8), DitherPrior((2,), 16, ch.step, decay=0.0)
    side.update(ch, z, context)
    plain.update(ch, z)
    t = ch(z)
    rate = side.rate(ch, z, t.value, context)
    assert float(rate.detach().mean()) < 0.5 * float(plain.rate(ch, z, t.value).detach().mean())
    tables = side.tables(t.eps.detach(), context)
    assert torch.allclose(tables.sum(-1), torch.ones(20000, 2, dtype=tables.dtype))
    picked = -torch.log2(tables.gather(-1, t.symbols.unsqueeze(-1)).squeeze(-1))
    assert torch.allclose(picked.float(), rate.detach(), rtol=1e-4, atol=1e-4)  # float32 cdf at rare symbols
    info = information_bits(t.symbols, tables)
    assert info <= stream_bits(t.symbols, tables) <= 1.01 * info + 23 * 8 + 64
    context.requires_grad_()
    side.rate(ch, z, ch(z).value, context).mean().backward()
    assert z.grad is not None and context.grad is None
    assert side.parameter_bits == 32 * 255 * 2 * 8 and side.density.shape == (8, 2, 256)


def test_a_side_prior_without_its_context_says_so():
    ch = DiscreteChannel(4)
    side = build_prior("side", ch, (3,), contexts=4)
    assert isinstance(side, SideDitherPrior) and side.needs_context and not DitherPrior((3,), 4, ch.step).needs_context
    with pytest.raises(ValueError, match="receiver's own value"):
        side.update(ch, torch.rand(10, 3))
    with pytest.raises(ValueError, match="contexts >= 1"):
        SideDitherPrior((3,), 4, ch.step, contexts=0)


def test_build_prior_by_kind_and_its_channel_rules():
    assert isinstance(build_prior("factorized", GumbelChannel(8), (2, 3)), SymbolPrior)
    assert isinstance(build_prior("dithered", DiscreteChannel(8), (2, 3)), DitherPrior)
    with pytest.raises(ValueError, match="model.prior=side needs a dithered quantizer"):
        build_prior("side", GumbelChannel(8), (2,))
    assert build_prior("dithered", RealChannel(), (4,)) is None  # no symbols, no prior
    with pytest.raises(ValueError, match="dithered quantizer"):
        build_prior("dithered", GumbelChannel(8), (2,))
    with pytest.raises(ValueError, match="dithered quantizer"):
        build_prior("dithered", DiscreteChannel(8, dither="none"), (2,))
    with pytest.raises(ValueError, match="model.prior"):
        build_prior("histogram", DiscreteChannel(8), (2,))


def test_a_symbol_channel_that_does_not_model_its_symbols_gets_no_prior():
    """A plugin channel with an alphabet but no symbol_probs still trains and codes (Elias-gamma,
    Huffman); it has no prior to fit or train against."""
    from dcomm.channels import SymbolChannel, Transmission

    class Plain(SymbolChannel):
        levels = 4

        def forward(self, u, eps=None):
            k = torch.round(u.detach() * 3)
            return Transmission(value=k / 3, symbols=k.long())

    assert Plain().alphabet_size == 4 and not Plain().models_symbols
    assert build_prior("factorized", Plain(), (3,)) is None
    assert DiscreteChannel(4).models_symbols and not RealChannel().models_symbols
