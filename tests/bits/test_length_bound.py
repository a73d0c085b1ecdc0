"""Length penalty and the exact expected code length, checked against real encodings; the ``loss`` group."""

from __future__ import annotations

import math

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from dcomm.channels import DiscreteChannel
from dcomm.bits.symbol_code import code_length
from dcomm.bits.length_bound import expected_code_length, length_penalty, max_code_length
from dcomm.losses import LengthLossConfig

LEVELS = (2, 4, 8, 16, 32)
Z_POINTS = (0.0, 0.013, 0.2, 2.5 / 7, 0.5, 0.77, 0.9, 1.0)
N_MC = 200_000


def _real_bits(z0: float, M: int, eps: torch.Tensor) -> torch.Tensor:
    """Payload bits of real encodings of the constant z0 under the given dither (units of d)."""
    ch = DiscreteChannel(M)
    k = ch.encode(torch.full(eps.shape, z0), eps)
    return code_length(k + 1).double()


# -- the bound ---------------------------------------------------------------------------------
@pytest.mark.parametrize("M", LEVELS)
def test_penalty_bounds_expected_length_on_a_grid(M: int) -> None:
    z = torch.linspace(0.0, 1.0, 100_001)
    ecl = expected_code_length(z, M).double()
    lp = length_penalty(z, M).double()
    assert torch.all(ecl <= lp + 1e-6)
    assert torch.all(ecl >= 0) and float(ecl.max()) <= max_code_length(M) + 1e-6
    assert float(ecl[0]) == 0.0 and float(lp[0]) == 0.0
    assert float(lp[-1]) == pytest.approx(math.log2(M + 1))
    assert float(ecl[-1]) == pytest.approx(max_code_length(M))
    # the bound needs the dither: plain rounding jumps above it just past a half step (M > 2)
    assert bool(torch.all(expected_code_length(z, M, dithered=False).double() <= lp + 1e-6)) is (M == 2)


@settings(max_examples=300, deadline=None)
@given(M=st.integers(2, 256), z=st.floats(0.0, 1.0, width=32))
def test_penalty_bounds_expected_length_any_point(M: int, z: float) -> None:
    zt = torch.tensor([z])
    assert float(expected_code_length(zt, M)) <= float(length_penalty(zt, M)) + 1e-6


def test_max_code_length() -> None:
    assert [max_code_length(M) for M in (2, 3, 4, 7, 8, 9, 16, 32, 33)] == [1, 1, 2, 2, 3, 3, 4, 5, 5]


# -- the exact expectation against real encodings ----------------------------------------------
@pytest.mark.parametrize("M", LEVELS)
def test_expected_length_matches_monte_carlo(M: int) -> None:
    gen = torch.Generator().manual_seed(300 + M)
    for z0 in Z_POINTS:
        eps = torch.rand(N_MC, generator=gen) - 0.5
        bits = _real_bits(z0, M, eps)
        mean, se = float(bits.mean()), float(bits.std()) / math.sqrt(N_MC)
        exact = float(expected_code_length(torch.tensor([z0]), M))
        assert abs(mean - exact) <= 4 * se + 1e-6, (z0, mean, exact, se)


@pytest.mark.parametrize("M", LEVELS)
def test_expected_length_matches_stratified_quadrature(M: int) -> None:
    """Deterministic: eps on a midpoint grid of N points averages to the expectation within 1/N,
    so any formula error larger than ~1e-4 shows up, at many z."""
    n = 20_000
    eps = (torch.arange(n, dtype=torch.float64) + 0.5) / n - 0.5
    eps = eps.float()
    for z0 in torch.linspace(0.0, 1.0, 37).tolist() + [0.013, 0.77]:
        quad = float(_real_bits(z0, M, eps).mean())
        exact = float(expected_code_length(torch.tensor([z0]), M))
        assert abs(quad - exact) <= 2.0 / n + 1e-6, (z0, quad, exact)


def test_wrong_formula_is_far_off() -> None:
    """``floor(log2(z/d + 1))`` (no averaging over the two neighbouring symbols) fails the same
    Monte Carlo check by many standard errors, so the check discriminates."""
    gen = torch.Generator().manual_seed(99)
    worst = 0.0
    for M in LEVELS:
        d = 1.0 / (M - 1)
        for z0 in Z_POINTS:
            eps = torch.rand(N_MC, generator=gen) - 0.5
            bits = _real_bits(z0, M, eps)
            mean, se = float(bits.mean()), float(bits.std()) / math.sqrt(N_MC)
            wrong = math.floor(math.log2(z0 / d + 1))
            if se > 0:
                worst = max(worst, abs(mean - wrong) / se)
            if M == 8 and z0 == 2.5 / 7:  # z/d = 2.5: k is 2 or 3 with equal odds
                assert mean == pytest.approx(1.5, abs=4 * se)
                assert wrong == 1
    assert worst > 50


@pytest.mark.parametrize("M", LEVELS)
def test_undithered_expectation_is_the_actual_length(M: int) -> None:
    z = torch.linspace(0.0, 1.0, 10_001)
    t = DiscreteChannel(M, dither="none")(z)
    assert torch.equal(expected_code_length(z, M, dithered=False), code_length(t.symbols + 1).float())


# -- the channel delegates ---------------------------------------------------------------------
@pytest.mark.parametrize("M", LEVELS)
def test_channel_expected_bits_and_penalty_delegate(M: int) -> None:
    torch.manual_seed(M)
    z = torch.rand(1000)
    shared, plain = DiscreteChannel(M), DiscreteChannel(M, dither="none")
    assert torch.equal(shared.expected_bits(z), expected_code_length(z, M, dithered=True))
    assert torch.equal(plain.expected_bits(z), expected_code_length(z, M, dithered=False))
    assert torch.equal(shared.penalty(z), length_penalty(z, M))
    assert torch.allclose(shared.penalty(z), torch.log2(M * z + 1))
    clamp = DiscreteChannel(M, out_of_range="clamp")
    u = torch.tensor([-0.5, 0.3, 1.7])
    assert torch.equal(clamp.expected_bits(u), expected_code_length(u.clamp(0, 1), M))
    # the realised payload averages to expected_bits (same z, many draws)
    zz = torch.full((N_MC,), 0.61)
    bits = shared.payload_bits(shared(zz))
    assert float(bits.mean()) == pytest.approx(float(shared.expected_bits(zz[:1])), abs=4 * float(bits.std()) / math.sqrt(N_MC) + 1e-6)


@pytest.mark.parametrize("M", LEVELS)
def test_penalty_is_differentiable(M: int) -> None:
    z = torch.linspace(0.0, 1.0, 101, requires_grad=True)
    DiscreteChannel(M).penalty(z).sum().backward()
    g = z.grad
    assert g is not None and torch.isfinite(g).all() and torch.all(g > 0)
    assert torch.allclose(g, M / ((M * z.detach() + 1) * math.log(2)))


def test_penalty_schedule_delay_then_linear_ramp():
    cfg = LengthLossConfig("length", 0.4, delay=100, ramp=50)
    assert [cfg.weight(p) for p in (0, 99, 100, 125, 150, 10_000)] == [0.0, 0.0, 0.0, 0.2, 0.4, 0.4]
    assert LengthLossConfig("length", 0.4, 0, 0).weight(0) == 0.4
    with pytest.raises(ValueError, match="loss.delay"):
        LengthLossConfig("length", 0.4, -1, 0)


@pytest.mark.parametrize("values, message", [
    (("length", -0.1, 0, 0), "loss.lam must be a finite float >= 0, got -0.1"),
    (("length", True, 0, 0), "loss.lam must be a finite float >= 0, got True"),
    (("length", float("nan"), 0, 0), "loss.lam must be a finite float >= 0, got nan"),
    (("length", 0.1, 1.5, 0), "loss.delay must be an integer >= 0, got 1.5"),
    (("length", 0.1, 0, -2), "loss.ramp must be an integer >= 0, got -2"),
])
def test_loss_config_ranges(values, message):
    with pytest.raises(ValueError) as exc:
        LengthLossConfig(*values)
    assert str(exc.value) == message


def test_schedule_is_irrelevant_only_without_a_penalty():
    """At lam = rate = 0 the schedule changes nothing, and rate = 0 is no rate term
    (dcomm.config.effective_config drops them)."""
    assert LengthLossConfig.irrelevant_keys({"lam": 0.0, "delay": 5, "ramp": 5}) == {"delay", "ramp", "rate"}
    assert LengthLossConfig.irrelevant_keys({"lam": 0.1, "delay": 5, "ramp": 5, "rate": 0.0}) == {"rate"}
    assert LengthLossConfig.irrelevant_keys({"lam": 0.0, "delay": 5, "ramp": 5, "rate": 0.3}) == set()
    rate = LengthLossConfig("length", 0.0, 4, 4, rate=0.3)
    assert [rate.rate_weight(p) for p in (0, 4, 6, 8)] == [0.0, 0.0, 0.15, 0.3] and rate.weight(8) == 0.0
    assert [rate.full(p) for p in (7, 8)] == [False, True]
    zero = LengthLossConfig("length", 0.0, 5, 5)
    assert [zero.weight(p) for p in (0, 5, 7, 100)] == [0.0] * 4
