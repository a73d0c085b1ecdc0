"""The links every channel layer shares (``dcomm/gnn/links.py``), tested on the GAT, GCN and GraphSAGE alike:
the real channel gives PyG's layer, nothing reaches a receiver except through the channel, gradients cross
it, bits are counted on links only, self-loops are free, faults erase, the execution hooks replace values."""

from __future__ import annotations

import math

import pytest
import torch
from torch_geometric.nn import GATConv, GCNConv, SAGEConv

from dcomm.channels import BernoulliChannel, DiscreteChannel, NoneChannel, RealChannel
from dcomm.gnn import ChannelGATConv, ChannelGCNConv, ChannelSAGEConv
from dcomm.link.faults import FaultConfig

KINDS = ("gat", "gcn", "sage")
SHAPE = {"gat": (3, 5), "gcn": (15,), "sage": (6,)}  # each layer's message per link


@pytest.fixture
def graph():
    g = torch.Generator().manual_seed(0)
    x = torch.randn(40, 12, generator=g)
    ei = torch.randint(0, 40, (2, 200), generator=g)
    ei = ei[:, ei[0] != ei[1]]
    return x, ei


def _layer(kind, channel, **kw):
    torch.manual_seed(1)
    if kind == "gat":
        return ChannelGATConv(12, 5, channel, heads=3, **kw)
    if kind == "gcn":
        return ChannelGCNConv(12, 15, channel, **kw)
    return ChannelSAGEConv(12, 7, channel, message_channels=6, **kw)


def _plain(kind):
    """PyG's layer of the same kind (for what it leaks)."""
    torch.manual_seed(1)
    return {"gat": lambda: GATConv(12, 5, heads=3), "gcn": lambda: GCNConv(12, 15),
            "sage": lambda: SAGEConv(12, 7, project=True)}[kind]().eval()


def _no_loops(kind):
    """The layer's option that adds no self-loops (GraphSAGE's mean never adds any)."""
    return {} if kind == "sage" else {"add_self_loops": False}


@pytest.mark.parametrize("kind", KINDS)
def test_real_channel_equals_the_pyg_layer(graph, kind):
    """Bit for bit for GCN and GraphSAGE; the GAT computes the sender's attention term per link from
    what arrived, so it equals GATConv to float rounding."""
    x, ei = graph
    conv = _layer(kind, RealChannel())
    if kind == "sage":  # a 6-wide projected message: SAGEConv on (projection, input)
        ref = SAGEConv((6, 12), 7)
        ref.load_state_dict({k: v for k, v in conv.state_dict().items() if k.startswith(("lin_l", "lin_r"))})
        expected = ref((conv.lin(x).relu(), x), ei)
    else:
        ref = _plain(kind)
        ref.load_state_dict(conv.state_dict(), strict=False)
        expected = ref(x, ei)
    out = conv(x, ei)
    if kind == "gat":
        torch.testing.assert_close(out, expected, rtol=0, atol=1e-6)
    else:
        assert torch.equal(out, expected)


@pytest.mark.parametrize("kind", KINDS)
def test_nothing_leaks_around_a_silent_channel(graph, kind):
    """With the none channel a node's output cannot depend on its neighbours' features; PyG's layer's does."""
    x, ei = graph
    conv = _layer(kind, NoneChannel()).eval()
    target = int(ei[1, 0])
    x2 = x.clone()
    others = torch.arange(40) != target
    x2[others] += torch.randn_like(x2[others]) * 3
    assert torch.equal(conv(x, ei)[target], conv(x2, ei)[target])
    ref = _plain(kind)
    assert not torch.equal(ref(x, ei)[target], ref(x2, ei)[target])


@pytest.mark.parametrize("kind", KINDS)
def test_receiver_sees_only_symbols(graph, kind):
    """Neighbour features that quantize to the same symbols leave the receiver's output bit-identical
    (dither off, so zhat = k d); PyG's layer's output changes."""
    x, ei = graph
    conv = _layer(kind, DiscreteChannel(4, dither="none")).eval()
    target = int(ei[1, 0])
    x2 = x.clone()
    others = torch.arange(40) != target
    x2[others] += 1e-5
    out, k = conv(x, ei), conv.messages.sent
    out2, k2 = conv(x2, ei), conv.messages.sent
    into = ei[1] == target
    assert torch.equal(k[into], k2[into])
    assert torch.equal(out[target], out2[target])
    ref = _plain(kind)
    assert not torch.equal(ref(x, ei)[target], ref(x2, ei)[target])


@pytest.mark.parametrize("kind", KINDS)
def test_a_receiver_reads_only_its_own_features_and_the_values_on_its_links(graph, kind):
    """The execution hooks (``link_eps``, ``link_values``): with every link's value handed in (rebuilt
    from the symbols another input sent), a receiver's output is the one it gets when its neighbours
    hold that input and it keeps its own features."""
    x, ei = graph
    conv = _layer(kind, DiscreteChannel(8)).eval()
    x2 = x + torch.randn_like(x)
    with conv.channel.replay(7):
        out2 = conv(x2, ei)
    m = conv.messages
    conv.link_eps, conv.link_values = m.eps, (torch.arange(ei.shape[1]), conv.channel.receive(m.sent, m.eps))
    try:
        mixed = conv(x, ei)
    finally:
        conv.link_eps, conv.link_values = None, None
    for target in ei[1].unique()[:6]:
        x3 = x2.clone()
        x3[target] = x[target]
        with conv.channel.replay(7):
            torch.testing.assert_close(mixed[target], conv(x3, ei)[target], rtol=0, atol=1e-6)
    assert not torch.allclose(mixed[ei[1]], out2[ei[1]])  # the receivers' own features count


@pytest.mark.parametrize("kind", KINDS)
def test_gradient_crosses_the_discrete_channel_to_the_neighbours(graph, kind):
    x, ei = graph
    conv = _layer(kind, DiscreteChannel(16))
    target = int(ei[1, 0])
    x = x.clone().requires_grad_()
    conv(x, ei)[target].pow(2).sum().backward()
    senders = ei[0, ei[1] == target]
    assert x.grad[senders].abs().sum() > 0  # straight through the quantizer (a ReLU may zero a sender's)
    others = torch.ones(40, dtype=torch.bool)
    others[senders] = others[target] = False
    assert not x.grad[others].any()  # and along the target's links only
    assert conv.lin.weight.grad.abs().sum() > 0


@pytest.mark.parametrize("kind", KINDS)
def test_bernoulli_is_rejected_with_a_clear_error(kind):
    with pytest.raises(ValueError, match="no gradient"):
        _layer(kind, BernoulliChannel(8))


@pytest.mark.parametrize("kind", KINDS)
def test_bits_are_counted_on_links_only(graph, kind):
    x, ei = graph
    conv = _layer(kind, DiscreteChannel(8)).eval()
    conv(x, ei)
    m = conv.messages
    assert m.payload_bits.shape == (ei.shape[1],) and m.sent.shape == (ei.shape[1], *SHAPE[kind])
    assert m.elements == math.prod(SHAPE[kind])
    dims = tuple(range(1, m.sent.dim()))
    assert torch.equal(m.payload_bits, torch.floor(torch.log2(m.sent.double() + 1)).sum(dims).float())


@pytest.mark.parametrize("kind", KINDS)
def test_node_dither_broadcasts_one_message_per_sender(graph, kind):
    x, ei = graph
    conv = _layer(kind, DiscreteChannel(16), dither="node").eval()
    conv(x, ei)
    k, src = conv.messages.sent, ei[0]
    for s in src.unique()[:10]:
        rows = k[src == s]
        assert (rows == rows[0]).all()
    edge = _layer(kind, DiscreteChannel(16)).eval()
    edge(x, ei)
    s = src.bincount().argmax()
    assert not (edge.messages.sent[src == s] == edge.messages.sent[src == s][0]).all()


@pytest.mark.parametrize("kind", KINDS)
def test_penalty_gradient_lowers_sender_bias(graph, kind):
    x, ei = graph
    conv = _layer(kind, DiscreteChannel(16))
    conv(x, ei)
    conv.messages.penalty.backward()
    assert (conv.codec.bias.grad > 0).all()  # descending the penalty lowers z everywhere


@pytest.mark.parametrize("kind", KINDS)
def test_self_loops_anywhere_in_edge_index_bypass_the_channel(graph, kind):
    """Self-loops given explicitly take the general (gathered) path wherever they sit: same output, no bits."""
    x, ei = graph
    loops = torch.arange(40).repeat(2, 1)
    conv = _layer(kind, DiscreteChannel(4, dither="none"), **_no_loops(kind)).eval()
    tail = conv(x, torch.cat([ei, loops], 1))
    bits_tail = conv.messages.payload_bits
    head = conv(x, torch.cat([loops, ei], 1))
    torch.testing.assert_close(head, tail, rtol=0, atol=1e-6)
    assert torch.equal(conv.messages.payload_bits, bits_tail) and bits_tail.numel() == ei.shape[1]


@pytest.mark.parametrize("kind", KINDS)
def test_a_graph_of_self_loops_only_sends_nothing(graph, kind):
    x, _ = graph
    conv = _layer(kind, DiscreteChannel(4), **_no_loops(kind))
    conv(x, torch.tensor([[0], [0]]))
    assert conv.messages.elements == 0
    conv.eval()
    conv(x, torch.tensor([[0], [0]]))
    assert conv.messages.payload_bits.numel() == 0


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("channel", [DiscreteChannel(8, dither="none"), RealChannel()], ids=["discrete", "real"])
def test_an_erased_link_reads_as_zeros_and_a_perfect_one_changes_nothing(graph, kind, channel):
    x, ei = graph
    links = ei.shape[1]
    clean = _layer(kind, channel).eval()
    lost = _layer(kind, channel, faults=FaultConfig(erase=1.0)).eval()
    out = lost(x, ei)
    assert lost.erased == links
    clean.link_values = (torch.arange(links), torch.full((links, *SHAPE[kind]), clean.codec.silent))
    assert torch.equal(out, clean(x, ei))
    clean.link_values = None
    assert torch.equal(_layer(kind, channel, faults=FaultConfig()).eval()(x, ei), clean(x, ei))


@pytest.mark.parametrize("kind", KINDS)
def test_nothing_crosses_an_erased_link_and_half_the_links_are_erased_at_rate_half(graph, kind):
    x, ei = graph
    conv = _layer(kind, DiscreteChannel(8), faults=FaultConfig(erase=1.0)).eval()
    target = int(ei[1, 0])
    x2 = x.clone()
    others = torch.arange(40) != target
    x2[others] += torch.randn_like(x2[others]) * 3
    torch.manual_seed(5)
    a = conv(x, ei)[target]
    torch.manual_seed(5)
    assert torch.equal(a, conv(x2, ei)[target])
    half = _layer(kind, DiscreteChannel(8), faults=FaultConfig(erase=0.5))
    torch.manual_seed(3)
    half(x, ei)
    assert 0.35 < half.erased / ei.shape[1] < 0.65


@pytest.mark.parametrize("kind", ("gat", "gcn"))
def test_a_side_prior_gets_each_links_receiver_own_sender_output(graph, kind):
    """The context of link j -> i is what i sends itself (its self-loop's z), never the link's own."""
    x, ei = graph
    conv = _layer(kind, DiscreteChannel(8), prior="side", prior_contexts=4).eval()
    conv(x, ei)
    own, _ = conv.codec.encode(conv.lin(x).view(-1, *SHAPE[kind]))
    torch.testing.assert_close(conv.messages.context, own[ei[1]], rtol=0, atol=1e-6)
    assert (conv.messages.context - conv.messages.sender).abs().amax() > 0.1
    assert conv.messages.prior_table().shape == (ei.shape[1], math.prod(SHAPE[kind]), 8)


def test_graphsage_refuses_a_side_prior():
    with pytest.raises(ValueError, match="does not send"):
        _layer("sage", DiscreteChannel(8), prior="side")


@pytest.mark.parametrize("kind", KINDS)
def test_a_node_without_links_keeps_its_row_of_the_output(kind):
    """The layers gather after their sender end (no ``x_j``), so the output size comes from the nodes,
    not from the largest receiver: trailing nodes without links still get a row."""
    x = torch.randn(10, 12)
    ei = torch.tensor([[0, 1, 2, 3], [1, 2, 3, 0]])
    for channel in (RealChannel(), DiscreteChannel(8)):
        assert _layer(kind, channel)(x, ei).shape[0] == 10


@pytest.mark.parametrize("kind", KINDS)
def test_per_sender_terms_equal_their_per_link_definitions(kind, graph):
    """The penalty, the factorized rate and the prior's fit run once per sender, counted per link: they
    equal the means and counts over the links' own copies of the sender outputs."""
    x, ei = graph
    conv = _layer(kind, DiscreteChannel(8))
    conv(x, ei)
    m = conv.messages
    u = m.sender  # each link's copy, (L, ...)
    assert m.links == u.shape[0] > 0 and torch.equal(m.weight, torch.bincount(m.src, minlength=x.shape[0]).float())
    torch.testing.assert_close(m.penalty, conv.channel.penalty(u).mean(), rtol=1e-6, atol=0)
    torch.testing.assert_close(m.rate, m.prior.rate(conv.channel, u, None).mean(), rtol=1e-6, atol=0)
    gu, gl = (torch.autograd.grad(t, m.nodes, retain_graph=True)[0] for t in (m.penalty, conv.channel.penalty(u).mean()))
    torch.testing.assert_close(gu, gl, rtol=1e-5, atol=1e-9)
    per_sender, per_link = (conv.channel.symbol_counts(t, len(SHAPE[kind]), w) for t, w in ((m.nodes, m.weight), (u, None)))
    torch.testing.assert_close(per_sender, per_link, rtol=1e-5, atol=1e-4)
    conv.eval()
    with torch.no_grad():
        conv(x, ei)
    m = conv.messages
    expected = conv.channel.expected_bits(m.sender).flatten(1).sum(-1)
    assert torch.equal(m.expected_bits, expected)
