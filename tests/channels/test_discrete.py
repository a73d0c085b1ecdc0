"""Numerics of the subtractively dithered quantizer (``DiscreteChannel``), its config, state and replay.

Every statistical test uses a fixed seed, so it is deterministic; the thresholds are chosen so
that the right formula passes with a wide margin and a wrong one fails by orders of magnitude.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.stats import kstest

from dcomm.channels import DiscreteChannel, SharedNoise
from dcomm.channels.discrete import REPLAY_STEP, DiscreteChannelConfig
from dcomm.bits.framed import decode_stream, encode_stream

LEVELS = (2, 4, 8, 16)
FIXED_Z = (0.0, 0.013, 0.5, 0.77, 1.0)
N = 200_000
P_MIN = 1e-3


def _ks_uniform_p(e: torch.Tensor, d: float) -> float:
    """KS p-value of ``e / d + 1/2`` against U(0, 1), i.e. of ``e`` against U(-d/2, d/2)."""
    return float(kstest((e.double() / d + 0.5).numpy(), "uniform").pvalue)


# -- the error is U(-d/2, d/2) -----------------------------------------------------------------
@pytest.mark.parametrize("M", LEVELS)
def test_error_is_uniform_and_bounded(M: int) -> None:
    torch.manual_seed(1000 + M)
    ch = DiscreteChannel(M)
    ch.train()
    z = torch.rand(N)
    t = ch(z)
    d = 1.0 / (M - 1)
    assert ch.step == pytest.approx(d)
    e = (t.value.double() - z.double())
    assert float(e.abs().max()) <= d / 2 + 1e-6
    assert _ks_uniform_p(e, d) > P_MIN
    # the first two moments of U(-d/2, d/2), 6 standard errors
    assert abs(float(e.mean())) < 6 * d / np.sqrt(12 * N)
    assert float(e.var()) == pytest.approx(d * d / 12, rel=0.02)


@pytest.mark.parametrize("M", LEVELS)
@pytest.mark.parametrize("z0", FIXED_Z)
def test_error_is_uniform_given_z(M: int, z0: float) -> None:
    """Independence from z: the conditional error distribution at each fixed z is U(-d/2, d/2)."""
    torch.manual_seed(2_000 + 100 * FIXED_Z.index(z0) + M)
    ch = DiscreteChannel(M)
    z = torch.full((100_000,), z0)
    e = ch(z).value.double() - z.double()
    d = 1.0 / (M - 1)
    assert float(e.abs().max()) <= d / 2 + 1e-6
    assert _ks_uniform_p(e, d) > P_MIN


@pytest.mark.parametrize("M", LEVELS)
def test_wrong_decoder_is_rejected(M: int) -> None:
    """The conditional KS test discriminates: ``zhat = k d + eps d`` (dither added, not
    subtracted) fails it on the same (z, eps) for which the right decoder passes. At z = 0 and
    z = 1 the wrong decoder happens to coincide with the right one, so only interior z count."""
    d = 1.0 / (M - 1)
    ch = DiscreteChannel(M)
    gen = torch.Generator().manual_seed(5 + M)
    for z0 in (0.013, 0.5, 0.77):
        z = torch.full((100_000,), z0)
        eps = torch.rand(z.shape, generator=gen) - 0.5
        k = ch.encode(z, eps)
        right = ch.decode(k, eps).double() - z.double()
        wrong = (k.double() * d + eps.double() * d) - z.double()
        assert _ks_uniform_p(right, d) > P_MIN
        assert _ks_uniform_p(wrong, d) < 1e-12, z0
    # unconditionally too (z ~ U(0, 1))
    z = torch.rand(N, generator=gen)
    eps = torch.rand(z.shape, generator=gen) - 0.5
    k = ch.encode(z, eps)
    assert _ks_uniform_p(ch.decode(k, eps).double() - z.double(), d) > P_MIN
    assert _ks_uniform_p(k.double() * d + eps.double() * d - z.double(), d) < 1e-12


@settings(max_examples=300, deadline=None)
@given(
    M=st.sampled_from((2, 3, 4, 8, 16, 255)),
    z=st.floats(0.0, 1.0, width=32),
    eps=st.floats(-0.5, 0.5, exclude_max=True, width=32),
)
def test_error_bound_and_symbol_formula_any_point(M: int, z: float, eps: float) -> None:
    """Adversarial points (grid points, eps at -1/2): k = round(z (M-1) + eps), |zhat - z| <= d/2."""
    ch = DiscreteChannel(M)
    zt, et = torch.tensor([z]), torch.tensor([eps])
    t = ch(zt, eps=et)
    k = int(t.symbols)
    assert 0 <= k <= M - 1
    y = float(zt.double()) * (M - 1) + float(et.double())
    # the channel rounds in float32: within one float32 ulp of a cell edge either neighbour is
    # right (hypothesis found z = 0.5, eps = -2**-24, M = 4: y = 1.5 - 6e-8 is a float32 tie)
    assert abs(k - y) <= 0.5 + 2.0**-23 * max(1.0, abs(y))
    assert abs(float(t.value.double()) - float(zt.double())) <= 0.5 / (M - 1) + 1e-6


# -- gradient ---------------------------------------------------------------------------------
@pytest.mark.parametrize("M", LEVELS)
def test_gradient_is_exactly_one(M: int) -> None:
    torch.manual_seed(M)
    ch = DiscreteChannel(M)
    z = torch.rand(4096, requires_grad=True)
    ch(z).value.sum().backward()
    assert z.grad is not None and torch.all(z.grad == 1.0)
    # and with a weighted loss the gradient is the weight itself (d zhat / d z = identity)
    z.grad = None
    w = torch.randn(4096)
    (ch(z).value * w).sum().backward()
    assert torch.equal(z.grad, w)


def test_clamp_gradient_is_one_outside_the_interval() -> None:
    """Documented: with out_of_range="clamp" the gradient still passes as 1."""
    ch = DiscreteChannel(8, out_of_range="clamp")
    u = torch.tensor([-0.7, -1e-3, 0.2, 1.0, 1.5, 3.0], requires_grad=True)
    ch(u).value.sum().backward()
    assert torch.all(u.grad == 1.0)


# -- two ends, same seed ----------------------------------------------------------
@pytest.mark.parametrize("M", LEVELS)
def test_receiver_with_same_seed_reconstructs_exactly(M: int) -> None:
    torch.manual_seed(M)
    sender = DiscreteChannel(M, noise=SharedNoise(7))
    receiver = DiscreteChannel(M)  # built separately, holds no noise of its own
    rx_noise, wrong_noise = SharedNoise(7), SharedNoise(8)
    for _ in range(3):  # several messages: both ends advance in lockstep
        z = torch.rand(64, 33)
        t = sender(z)
        # what actually travels is the byte stream of the symbols
        k, levels = decode_stream(encode_stream(t.symbols, M))
        assert levels == M
        k = k.reshape(z.shape)
        eps_rx = rx_noise.next(z.shape)
        assert torch.equal(eps_rx, t.eps)
        zhat_rx = receiver.decode(k, eps_rx)
        assert torch.equal(zhat_rx, t.value)  # bit for bit
        zhat_bad = receiver.decode(k, wrong_noise.next(z.shape))
        assert not torch.equal(zhat_bad, t.value)
        assert float((zhat_bad != t.value).float().mean()) > 0.99
    assert sender.noise.step == rx_noise.step == 3


# -- explicit modes ----------------------------------------------------------------------------
@pytest.mark.parametrize("M", LEVELS)
def test_eval_mode_symbols_and_exact_decode(M: int) -> None:
    torch.manual_seed(M)
    ch = DiscreteChannel(M)
    ch.eval()
    z = torch.rand(20_000)
    t = ch(z)
    assert t.symbols.dtype == torch.int64
    assert int(t.symbols.min()) >= 0 and int(t.symbols.max()) <= M - 1
    assert set(t.symbols.unique().tolist()) == set(range(M))  # every level gets used
    k = ch.encode(z, t.eps)
    assert torch.equal(k, t.symbols)
    assert torch.equal(ch.decode(k, t.eps), t.value)
    # the sender's value is (k - eps) d, to float32 rounding
    ref = ((k.double() - t.eps.double()) / (M - 1)).float()
    torch.testing.assert_close(t.value, ref, rtol=0, atol=2e-7)


@pytest.mark.parametrize("M", LEVELS)
def test_no_dither_is_plain_rounding_on_the_grid(M: int) -> None:
    torch.manual_seed(M)
    ch = DiscreteChannel(M, dither="none")
    z = torch.cat([torch.rand(10_000), torch.linspace(0, 1, 1001)])
    t = ch(z)
    d = 1.0 / (M - 1)
    assert torch.equal(t.eps, torch.zeros_like(z))
    grid = (torch.arange(M, dtype=torch.float64) / (M - 1)).float()
    assert torch.isin(t.value, grid).all()
    assert torch.equal(t.value, grid[t.symbols])
    # zhat = round(z / d) * d (float32 arithmetic may round either way within 1e-5 of a cell edge)
    y = z.double() * (M - 1)
    off = ((y - y.floor()) - 0.5).abs() > 1e-5
    assert off.float().mean() > 0.99
    assert torch.equal(t.symbols[off], torch.round(y).long()[off])
    assert torch.allclose(t.value.double()[off], (torch.round(z.double() / d) * d)[off], rtol=0, atol=1e-7)
    assert float((t.value.double() - z.double()).abs().max()) <= d / 2 + 1e-6
    # deterministic: a second call gives the same value
    assert torch.equal(ch(z).value, t.value)
    # grid points themselves are transmitted exactly
    assert torch.equal(ch(grid).value, grid)


def test_out_of_range_error_and_clamp() -> None:
    strict = DiscreteChannel(4)
    for bad in ([0.5, 1.2], [-0.1, 0.3], [float("nan")], [0.2, float("inf")]):
        with pytest.raises(ValueError):
            strict(torch.tensor(bad))
        with pytest.raises(ValueError):
            strict.encode(torch.tensor(bad), torch.zeros(len(bad)))
        with pytest.raises(ValueError):
            strict.expected_bits(torch.tensor(bad))
    strict(torch.tensor([0.0, 1.0]))  # the end points are in range
    clamp = DiscreteChannel(4, out_of_range="clamp")
    u = torch.tensor([-0.5, -1e-6, 0.3, 1.0 + 1e-6, 2.0])
    eps = torch.rand(u.shape) - 0.5
    t = clamp(u, eps=eps)
    ref = strict(u.clamp(0, 1), eps=eps)
    assert torch.equal(t.symbols, ref.symbols)
    assert torch.equal(t.value, ref.value)
    assert torch.equal(clamp.encode(u, eps), strict.encode(u.clamp(0, 1), eps))


@pytest.mark.parametrize("kwargs, message", [
    ({"levels": 1}, "channel.levels must be an integer >= 2, got 1"),
    ({"levels": 0}, "channel.levels must be an integer >= 2, got 0"),
    ({"levels": -3}, "channel.levels must be an integer >= 2, got -3"),
    ({"levels": 4.0}, "channel.levels must be an integer >= 2, got 4.0"),
    ({"levels": True}, "channel.levels must be an integer >= 2, got True"),
    ({"levels": 4, "dither": "x"}, "channel.dither must be one of shared, none; got 'x'"),
    ({"levels": 4, "out_of_range": "wrap"}, "channel.out_of_range must be one of error, clamp; got 'wrap'"),
])
def test_bad_constructor_args(kwargs, message) -> None:
    """The constructor validates through the config dataclass: the same one-line message, naming the key."""
    with pytest.raises(ValueError) as exc:
        DiscreteChannel(**kwargs)  # type: ignore[arg-type]
    assert str(exc.value) == message
    base = {"name": "discrete", "levels": 4, "dither": "shared", "out_of_range": "error", "seed": None}
    with pytest.raises(ValueError) as exc:
        DiscreteChannelConfig(**{**base, **kwargs})
    assert str(exc.value) == message


@pytest.mark.parametrize("seed", [-1, 1.5, True, "7"])
def test_bad_config_seed(seed) -> None:
    with pytest.raises(ValueError, match=r"^channel.seed must be null or an integer >= 0, got "):
        DiscreteChannelConfig(seed=seed)


def test_decode_rejects_bad_symbols() -> None:
    ch = DiscreteChannel(4)
    for k in (torch.tensor([4]), torch.tensor([-1]), torch.tensor([1.0])):
        with pytest.raises(ValueError):
            ch.decode(k, torch.zeros(1))


# -- replay ------------------------------------------------------------------------------------
@pytest.mark.parametrize("M", LEVELS)
def test_explicit_eps_reproduces_a_transmission(M: int) -> None:
    torch.manual_seed(M)
    ch = DiscreteChannel(M, noise=SharedNoise(3))
    z = torch.rand(500, 9)
    t1 = ch(z)
    assert ch.noise.step == 1
    t2 = ch(z, eps=t1.eps)
    assert ch.noise.step == 1  # a given eps draws nothing
    assert torch.equal(t2.symbols, t1.symbols)
    assert torch.equal(t2.value, t1.value)
    assert torch.equal(t2.eps, t1.eps)
    # a fresh draw is a different transmission
    t3 = ch(z)
    assert not torch.equal(t3.value, t1.value)


def test_from_config_uses_shared_seed() -> None:
    cfg = DiscreteChannelConfig(name="discrete", levels=8, dither="shared", out_of_range="error", seed=11)
    a, b = DiscreteChannel.from_config(cfg), DiscreteChannel.from_config(cfg)
    z = torch.rand(100)
    assert torch.equal(a(z).value, b(z).value)


def test_from_config_without_seed_draws_from_torch() -> None:
    ch = DiscreteChannel.from_config(DiscreteChannelConfig(levels=8))
    assert ch.noise is None and ch.get_state() == {}
    torch.manual_seed(5)
    a = ch(torch.rand(100))
    torch.manual_seed(5)
    b = ch(torch.rand(100))
    assert torch.equal(a.eps, b.eps)


# -- state and replay (the interface-wide checks are in test_interface.py) ----------------------
def test_state_is_the_shared_noise_position() -> None:
    ch = DiscreteChannel.from_config(DiscreteChannelConfig(levels=8, seed=11))
    z = torch.rand(50)
    assert ch.get_state() == {"noise_step": 0}
    ch(z), ch(z)
    state = ch.get_state()
    assert state == {"noise_step": 2}
    nxt = ch(z)
    other = DiscreteChannel.from_config(DiscreteChannelConfig(levels=8, seed=11))
    other.set_state(state)  # a fresh channel continues the stream exactly where the first one was
    assert torch.equal(other(z).eps, nxt.eps) and other.get_state() == {"noise_step": 3}
    with pytest.raises(ValueError, match="channel state has keys"):
        ch.set_state({})
    with pytest.raises(ValueError, match="channel state has keys"):
        DiscreteChannel(8).set_state(state)  # no stream to restore


def test_replay_rewinds_the_stream_and_restores_it() -> None:
    """Inside replay(seed) the dither is a fixed draw for that seed; on exit the stream continues
    where training left it, as if the evaluation had not happened."""
    ch, ref = (DiscreteChannel.from_config(DiscreteChannelConfig(levels=16, seed=3)) for _ in range(2))
    z = torch.rand(20, 7)
    ch(z), ref(z)
    with ch.replay(1):
        first = ch(z).eps
        assert ch.noise.step == REPLAY_STEP + 1 + 1
    with ch.replay(1):
        assert torch.equal(ch(z).eps, first)
    with ch.replay(2):
        assert not torch.equal(ch(z).eps, first)
    assert ch.get_state() == ref.get_state() == {"noise_step": 1}
    assert torch.equal(ch(z).eps, ref(z).eps)
    assert torch.equal(first, SharedNoise(3).draw(z.shape, REPLAY_STEP + 1))  # the documented position


def test_label_and_alphabet() -> None:
    ch = DiscreteChannel(8)
    assert ch.label() == "M=8" and ch.alphabet_size == 8 and ch.input_kind == "unit"
    assert ch.fixed_length is None and ch.differentiable


def test_rate_is_piecewise_linear_between_levels_with_the_prior_slope():
    """z (M - 1) = j + t: the rate is -(1 - t) log2 p(j) - t log2 p(j + 1), so its gradient in z is
    (M - 1)(log2 p(j) - log2 p(j + 1)); without dither it is the cost of round(z (M - 1))."""
    ch = DiscreteChannel(5)
    log2p = torch.log2(torch.tensor([[0.5, 0.2, 0.15, 0.1, 0.05]]))
    z = torch.tensor([[0.0], [0.1], [0.3], [0.5], [0.9], [1.0]], requires_grad=True)
    rate = ch.rate(z, log2p)
    y = z.detach() * 4
    j = y.floor().clamp(max=3).long()
    t = y - j
    lp = log2p[0]
    assert torch.allclose(rate, -((1 - t) * lp[j] + t * lp[j + 1]))
    rate.sum().backward()
    assert torch.allclose(z.grad, 4 * (lp[j] - lp[j + 1]))
    plain = DiscreteChannel(5, dither="none")
    assert torch.allclose(plain.rate(z.detach(), log2p), -lp[torch.round(y).long()])


@pytest.mark.parametrize("rule", ["error", "clamp"])
def test_transmit_rows_is_forward_of_the_gathered_rows_bit_for_bit(rule):
    """Per sender checks and scaling, per row dither and rounding: the same values, symbols and draws as
    ``forward(u[rows])``, the gradient summed per sender; ``value_only`` rebuilds the same value."""
    u = torch.rand(30, 4, 3) * (1.2 if rule == "clamp" else 1.0)
    u.requires_grad_(True)
    rows = torch.randint(0, 30, (200,), generator=torch.Generator().manual_seed(1))
    ch = DiscreteChannel(8, out_of_range=rule)
    torch.manual_seed(5)
    a = ch.transmit_rows(u, rows)
    torch.manual_seed(5)
    gathered = u.index_select(0, rows)
    b = ch(gathered)
    assert torch.equal(a.value, b.value) and torch.equal(a.symbols, b.symbols) and torch.equal(a.eps, b.eps)
    g = torch.randn(200, 4, 3)
    (ga,) = torch.autograd.grad(a.value, u, g)
    (gb,) = torch.autograd.grad(b.value, u, g)
    assert torch.equal(ga, gb)
    torch.manual_seed(5)
    lean = ch.transmit_rows(u, rows, value_only=True)
    assert torch.equal(lean.value, a.value) and lean.symbols is None and lean.eps is None
