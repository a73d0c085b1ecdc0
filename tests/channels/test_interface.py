"""The channel interface, checked on every registered channel (:data:`dcomm.registry.CHANNELS`):
wire round trip, alphabet, state, replay, label; and ``build_channel`` by name.

A channel registered later (a plugin imported before the tests) is checked too, from its config
dataclass's defaults.
"""

from __future__ import annotations

import pytest
import torch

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
from dcomm.channels.real import NoneChannelConfig, RealChannelConfig

N = 6  # message elements
SEEDED = "discrete-seeded"  # the discrete channel with a shared-noise seed (its own stream)
NAMES = [*CHANNELS.names(), SEEDED]


def make(name: str):
    if name == SEEDED:
        return build_channel(DiscreteChannelConfig(levels=8, seed=5))
    return CHANNELS.build(CHANNELS[name].config())


def sender_output(ch, batch: int = 40, seed: int = 0) -> torch.Tensor:
    """A valid input ``u`` for any channel: unit-interval values turned into its input kind."""
    z = torch.rand(batch, N, generator=torch.Generator().manual_seed(seed))
    return ch.unit_to_input(z)


def same(a, b) -> bool:
    """Two transmissions are the same use of the channel (every field, bit for bit)."""
    fields = ("value", "symbols", "eps", "log_prob")
    return all((getattr(a, f) is None and getattr(b, f) is None)
               or (getattr(a, f) is not None and getattr(b, f) is not None and torch.equal(getattr(a, f), getattr(b, f)))
               for f in fields)


@pytest.mark.parametrize("name", NAMES)
def test_wire_round_trip_and_bit_count(name):
    ch = make(name)
    t = ch(sender_output(ch))
    sent = t.sent
    assert sent.shape == ch.message_shape(sender_output(ch)) == (40, N)
    data = ch.compress(sent)
    back = ch.decompress(data, sent.numel())
    assert back.shape == (sent.numel(),)
    assert torch.equal(back, sent.detach().reshape(-1).to(back.dtype))
    assert ch.wire_bits(sent) == 8 * len(data)
    if data:  # the receiver knows how many elements to expect: another count is an error
        with pytest.raises(ValueError):
            ch.decompress(data, sent.numel() + 1)


@pytest.mark.parametrize("name", NAMES)
def test_alphabet_size_is_none_iff_no_symbols_are_sent(name):
    ch = make(name)
    t = ch(sender_output(ch))
    assert (ch.alphabet_size is None) == (t.symbols is None)
    if t.symbols is not None:
        assert t.symbols.dtype == torch.int64 and torch.equal(t.sent, t.symbols)
        assert int(t.symbols.min()) >= 0 and int(t.symbols.max()) < ch.alphabet_size
        assert ch.alphabet_size >= 2
    else:
        assert t.sent is t.value


@pytest.mark.parametrize("name", NAMES)
def test_value_and_accounting_shapes(name):
    ch = make(name)
    u = sender_output(ch)
    t = ch(u)
    shape = ch.message_shape(u)
    assert t.value.shape == shape and u.shape[-1] == ch.input_size(shape[-1])
    assert ch.payload_bits(t).shape == shape and ch.expected_bits(u).shape == shape
    assert ch.penalty(u).shape == shape
    assert bool((ch.payload_bits(t) >= 0).all())


@pytest.mark.parametrize("name", NAMES)
def test_state_round_trip_restores_the_stream_position(name):
    ch = make(name)
    u = sender_output(ch)
    ch(u)
    state = ch.get_state()
    assert isinstance(state, dict)
    torch.manual_seed(3)  # channels without a stream of their own draw from torch's generator
    nxt = ch(u)
    ch(u)  # move on
    ch.set_state(state)
    torch.manual_seed(3)
    assert same(ch(u), nxt)
    fresh = make(name)
    fresh.set_state(state)  # a new channel of the same config continues the same stream
    torch.manual_seed(3)
    assert same(fresh(u), nxt)
    with pytest.raises(ValueError):
        ch.set_state({**state, "not_a_key": 1})


def test_the_seeded_discrete_channel_has_a_state():
    ch = make(SEEDED)
    u = sender_output(ch)
    ch(u), ch(u)
    assert ch.get_state() == {"noise_step": 2}
    nxt = ch(u).eps
    ch.set_state({"noise_step": 2})
    assert torch.equal(ch(u).eps, nxt)  # the same next dither, exactly


@pytest.mark.parametrize("name", NAMES)
def test_replay_gives_the_same_output_twice_and_leaves_the_global_rng_alone(name):
    ch = make(name)
    u = sender_output(ch)
    ch(u)  # some use before: replay must not depend on it
    with ch.replay(11):
        first = ch(u)
    ch(u)  # training goes on between two evaluations
    with ch.replay(11):
        second = ch(u)
    assert same(first, second)
    after_state = ch.get_state()
    with ch.replay(11):
        ch(u)
    assert ch.get_state() == after_state  # the stream position is restored on exit
    torch.manual_seed(0)
    rng = torch.get_rng_state()
    with ch.replay(11):
        ch(u)
    assert torch.equal(torch.get_rng_state(), rng)  # the global generator is untouched
    with ch.replay(12):
        other = ch(u)
    if name not in ("real", "none"):  # a stochastic channel: another seed is another draw
        assert not same(first, other)


def test_replay_with_a_seeded_discrete_channel_is_the_same_dither_twice():
    """The fix: before, two evaluations in a row with ``channel.seed`` set used different dithers
    (the shared-noise stream moved on); now replay(seed) fixes that stream too."""
    ch = make(SEEDED)
    u = sender_output(ch)
    with ch.replay(0):
        a = ch(u)
    with ch.replay(0):
        b = ch(u)
    assert torch.equal(a.eps, b.eps) and torch.equal(a.value, b.value) and torch.equal(a.symbols, b.symbols)
    assert ch.get_state() == {"noise_step": 0}


@pytest.mark.parametrize("name", NAMES)
def test_label_is_a_short_name(name):
    label = make(name).label()
    assert isinstance(label, str) and label.strip() == label and label


def test_labels_of_the_builtin_channels():
    assert [c.label() for c in (RealChannel(), NoneChannel(), DiscreteChannel(16), GumbelChannel(4),
                                BernoulliChannel(40))] == ["real", "none", "M=16", "Gumbel M=4", "RCL 40 bits"]


def test_gumbel_value_is_the_grid_level_exactly_with_a_gradient():
    torch.manual_seed(0)
    ch = GumbelChannel(8)
    u = torch.randn(128, 5 * 8, requires_grad=True)
    t = ch(u)
    assert torch.equal(t.value, ch.grid[t.symbols])
    (t.value * torch.randn_like(t.value)).sum().backward()
    assert u.grad is not None and float(u.grad.abs().sum()) > 0


@pytest.mark.parametrize("name", NAMES)
def test_unit_to_input_is_a_valid_input(name):
    """A codec that always emits [0, 1] values works with every channel through unit_to_input."""
    ch = make(name)
    z = torch.linspace(0, 1, 11).repeat(3, 1)
    t = ch(ch.unit_to_input(z))
    assert t.value.shape == z.shape


# -- build_channel / the registry by name -----------------------------------------------------------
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
    # the built-in channels are exactly these five (a plugin loaded in this process may add more)
    assert {n for n in CHANNELS if CHANNELS[n].cls.__module__.startswith("dcomm.")} == {
        "real", "discrete", "bernoulli", "gumbel", "none"}
    assert str(info.value) == f"channel.name must be one of {', '.join(CHANNELS.names())}; got None"


def test_registry_entries_pair_each_class_with_its_config():
    for name, cls, config in (("real", RealChannel, RealChannelConfig), ("none", NoneChannel, NoneChannelConfig),
                              ("discrete", DiscreteChannel, DiscreteChannelConfig),
                              ("bernoulli", BernoulliChannel, BernoulliChannelConfig),
                              ("gumbel", GumbelChannel, GumbelChannelConfig)):
        assert (CHANNELS[name].cls, CHANNELS[name].config, cls.registry_name) == (cls, config, name)
        assert config().name == name


def _skewed_log2p(levels: int) -> torch.Tensor:
    p = torch.softmax(torch.randn(N, levels, generator=torch.Generator().manual_seed(3)), -1)
    return torch.log2(p)


@pytest.mark.parametrize("name", NAMES)
def test_rate_is_the_expected_information_of_the_sent_symbol(name):
    """``rate`` equals the Monte Carlo mean of ``-log2 p(k)`` over the channel's randomness, and
    ``symbol_counts`` the mean symbol histogram; channels without symbols have neither."""
    ch = make(name)
    if ch.alphabet_size is None:
        with pytest.raises(NotImplementedError):
            ch.symbol_probs(sender_output(ch))
        return
    torch.manual_seed(0)
    u = sender_output(ch, batch=4)
    log2p = _skewed_log2p(ch.alphabet_size)
    draws = 4000
    k = ch(u.unsqueeze(0).expand(draws, *u.shape).reshape(-1, u.shape[-1])).symbols.reshape(draws, 4, N)
    info = -log2p.expand(draws, 4, N, ch.alphabet_size).gather(-1, k.unsqueeze(-1)).squeeze(-1)
    rate = ch.rate(u, log2p)
    assert rate.shape == (4, N)
    assert torch.allclose(info.mean(0), rate, atol=6 * float(info.std(0).max()) / draws**0.5)
    probs = ch.symbol_probs(u)
    assert torch.allclose(probs.sum(-1), torch.ones(4, N), atol=1e-6)
    hist = torch.nn.functional.one_hot(k, ch.alphabet_size).float().mean(0)
    assert torch.allclose(hist, probs, atol=0.05)
    assert torch.allclose(ch.symbol_counts(u, 1), probs.sum(0), atol=1e-4)


@pytest.mark.parametrize("name", NAMES)
def test_entropy_coded_round_trip_is_checked_and_near_the_rate(name):
    ch = make(name)
    if ch.alphabet_size is None:
        return
    from dcomm.bits.ans import HEADER_BITS, information_bits

    torch.manual_seed(1)
    table = torch.softmax(torch.randn(N, ch.alphabet_size) * 2, -1)
    k = torch.multinomial(table, 5000, replacement=True).t()  # 5000 messages from the prior itself
    bits = ch.coded_bits(k, table)
    assert torch.equal(ch.entropy_decompress(ch.entropy_compress(k, table), table), k)
    info = information_bits(k, table)
    assert info - 64 <= bits - HEADER_BITS <= 1.001 * info + 64
    with pytest.raises(ValueError):
        ch.entropy_decompress(ch.entropy_compress(k, table), table[:-1])  # another message length
