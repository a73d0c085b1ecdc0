"""ChannelGATConv: equivalence with GATConv, no leak around the channel, gradients, accounting,
self-loops versus bipartite links."""

from __future__ import annotations

import pytest
import torch
from torch_geometric.nn import GATConv

from dcomm.channels import BernoulliChannel, DiscreteChannel, GumbelChannel, NoneChannel, RealChannel
from dcomm.gnn import ChannelGATConv


@pytest.fixture
def graph():
    g = torch.Generator().manual_seed(0)
    x = torch.randn(40, 12, generator=g)
    ei = torch.randint(0, 40, (2, 200), generator=g)
    ei = ei[:, ei[0] != ei[1]]
    return x, ei


def _conv(channel, **kw):
    torch.manual_seed(1)
    return ChannelGATConv(12, 5, channel, heads=3, **kw)


def test_real_channel_equals_gatconv(graph):
    x, ei = graph
    torch.manual_seed(1)
    ref = GATConv(12, 5, heads=3)
    conv = ChannelGATConv(12, 5, RealChannel(), heads=3)
    conv.load_state_dict(ref.state_dict(), strict=False)
    out_ref, (ei_ref, a_ref) = ref(x, ei, return_attention_weights=True)
    out, (ei_out, a) = conv(x, ei, return_attention_weights=True)
    assert torch.equal(ei_ref, ei_out)
    torch.testing.assert_close(out, out_ref, rtol=0, atol=1e-6)
    torch.testing.assert_close(a, a_ref, rtol=0, atol=1e-7)


def test_nothing_leaks_around_a_silent_channel(graph):
    """With the none channel a node's output cannot depend on its neighbours' features:
    plain GATConv would leak them through the attention logits."""
    x, ei = graph
    conv = _conv(NoneChannel()).eval()
    target = int(ei[1, 0])
    x2 = x.clone()
    others = torch.arange(40) != target
    x2[others] += torch.randn_like(x2[others]) * 3
    assert torch.equal(conv(x, ei)[target], conv(x2, ei)[target])
    ref = GATConv(12, 5, heads=3).eval()
    assert not torch.equal(ref(x, ei)[target], ref(x2, ei)[target])


def test_receiver_sees_only_symbols(graph):
    """Neighbour features that quantize to the same symbols leave the receiver's output
    bit-identical (dither off, so zhat = k d); plain GATConv changes."""
    x, ei = graph
    conv = _conv(DiscreteChannel(4, dither="none")).eval()
    target = int(ei[1, 0])
    x2 = x.clone()
    others = torch.arange(40) != target
    x2[others] += 1e-5
    out, k = conv(x, ei), conv.messages.sent
    out2, k2 = conv(x2, ei), conv.messages.sent
    into = ei[1] == target
    assert torch.equal(k[into], k2[into])
    assert torch.equal(out[target], out2[target])
    ref = GATConv(12, 5, heads=3).eval()
    assert not torch.equal(ref(x, ei)[target], ref(x2, ei)[target])


def test_gradient_reaches_sender_through_discrete_channel(graph):
    x, ei = graph
    conv = _conv(DiscreteChannel(16))
    conv(x, ei).pow(2).sum().backward()
    assert conv.lin.weight.grad is not None and conv.lin.weight.grad.abs().sum() > 0
    assert conv.att_src.grad.abs().sum() > 0


def test_gumbel_channel_in_gat_has_gradient(graph):
    x, ei = graph
    conv = _conv(GumbelChannel(4))
    conv(x, ei).sum().backward()
    assert conv.lin.weight.grad.abs().sum() > 0


def test_bernoulli_is_rejected_with_a_clear_error():
    with pytest.raises(ValueError, match="no gradient"):
        ChannelGATConv(12, 5, BernoulliChannel(8))


def test_bits_are_counted_on_real_edges_only(graph):
    x, ei = graph
    conv = _conv(DiscreteChannel(8)).eval()
    conv(x, ei)
    m = conv.messages
    assert m.payload_bits.shape == (ei.shape[1],)  # self-loops excluded
    assert m.elements == 15
    assert torch.equal(m.payload_bits, (torch.floor(torch.log2(m.sent.double() + 1))).sum((1, 2)).float())


def test_node_dither_broadcasts_one_message_per_sender(graph):
    x, ei = graph
    conv = _conv(DiscreteChannel(16), dither="node").eval()
    conv(x, ei)
    k = conv.messages.sent
    src = ei[0]
    for s in src.unique()[:10]:
        rows = k[src == s]
        assert (rows == rows[0]).all()
    conv_e = _conv(DiscreteChannel(16), dither="edge").eval()
    conv_e(x, ei)
    ke = conv_e.messages.sent
    s = src.bincount().argmax()
    assert not (ke[src == s] == ke[src == s][0]).all()


def test_a_side_prior_gets_each_links_receiver_own_sender_output(graph):
    """The context of link j -> i is what i sends itself (its self-loop's z), never the link's own."""
    x, ei = graph
    conv = _conv(DiscreteChannel(8), prior="side", prior_contexts=4).eval()
    conv(x, ei)
    msgs = conv.messages
    own, _ = conv.codec.encode(conv.lin(x).view(-1, 3, 5))  # every node's z: the sender end's output
    # to float rounding: the layer applies the sigmoid per edge, and the CPU's vectorised kernels may round
    # a lane differently from a per-node call (seen: 6e-8 on 4 of 194 edges); a link's own z differs by far more
    torch.testing.assert_close(msgs.context, own[ei[1]], rtol=0, atol=1e-6)
    torch.testing.assert_close(msgs.sender, own[ei[0]], rtol=0, atol=1e-6)
    assert (msgs.context - msgs.sender).abs().amax() > 0.1
    assert msgs.prior_table().shape == (ei.shape[1], 15, 8)
    plain = _conv(DiscreteChannel(8), prior="dithered").eval()
    plain(x, ei)
    assert plain.messages.context is None  # priors without contexts cost nothing more


def test_penalty_gradient_lowers_sender_bias(graph):
    x, ei = graph
    conv = _conv(DiscreteChannel(16))
    conv(x, ei)
    conv.messages.penalty.backward()
    assert (conv.codec.bias.grad > 0).all()  # descending the penalty lowers z everywhere


def test_self_loops_anywhere_in_edge_index_bypass_the_channel(graph):
    """Self-loops given explicitly (not appended by GATConv) take the general path, same result."""
    x, ei = graph
    loops = torch.arange(40).repeat(2, 1)
    conv = _conv(DiscreteChannel(4, dither="none"), add_self_loops=False).eval()
    tail = conv(x, torch.cat([ei, loops], 1))
    bits_tail = conv.messages.payload_bits
    head = conv(x, torch.cat([loops, ei], 1))
    torch.testing.assert_close(head, tail, rtol=0, atol=1e-6)
    assert torch.equal(conv.messages.payload_bits, bits_tail) and bits_tail.numel() == ei.shape[1]


@pytest.mark.parametrize("offset", [0.0, 0.5])
def test_receiver_offset_sets_what_the_free_symbol_means(offset):
    """k = 0 costs no bits; with offset 0 it reads as a silent element (mean 0 under the dither)."""
    torch.manual_seed(0)
    conv = ChannelGATConv(4, 8, DiscreteChannel(16), heads=2, sender_gain=1.0, receiver_gain=2.0,
                          receiver_offset=offset)
    z = torch.zeros(20000, 2, 8)  # a sender that is off
    sent = conv.channel(z)
    assert int(sent.symbols.max()) == 0 and float(conv.channel.payload_bits(sent).sum()) == 0.0
    value = conv.codec.decode(sent.value)
    assert torch.allclose(value, 2.0 * (sent.value - offset))
    assert abs(float(value.mean()) + 2.0 * offset) < 0.01


# -- bipartite graphs: every edge is a link ------------------------------------------------------
def _bipartite():
    g = torch.Generator().manual_seed(2)
    x_src, x_dst = torch.randn(30, 12, generator=g), torch.randn(20, 12, generator=g)
    ei = torch.stack([torch.randint(0, 30, (120,), generator=g), torch.randint(0, 20, (120,), generator=g)])
    ei = torch.cat([ei, torch.tensor([[0, 3, 7], [0, 3, 7]])], 1)  # edges j == i: other nodes, same numbers
    return x_src, x_dst, ei


def test_bipartite_real_channel_equals_gatconv():
    x_src, x_dst, ei = _bipartite()
    for loops in (False, True):
        torch.manual_seed(1)
        ref = GATConv(12, 5, heads=3, add_self_loops=loops)
        conv = ChannelGATConv(12, 5, RealChannel(), heads=3, add_self_loops=loops)
        conv.load_state_dict(ref.state_dict(), strict=False)
        out_ref, (ei_ref, a_ref) = ref((x_src, x_dst), ei, return_attention_weights=True)
        out, (ei_out, a) = conv((x_src, x_dst), ei, return_attention_weights=True)
        assert out.shape == (20, 15) and torch.equal(ei_ref, ei_out)
        torch.testing.assert_close(out, out_ref, rtol=0, atol=1e-6)
        torch.testing.assert_close(a, a_ref, rtol=0, atol=1e-7)


def test_bipartite_edge_j_equals_i_crosses_the_channel():
    """In a bipartite graph source 0 and target 0 are different nodes: the edge 0 -> 0 is a link,
    its bits are counted and the target reads the channel's reconstruction. On a plain graph the
    same index pair is a self-loop: no bits, and the node reads its own value."""
    x_src, x_dst, _ = _bipartite()
    only = torch.tensor([[0], [0]])  # one edge, into target 0
    conv = _conv(DiscreteChannel(4, dither="none"), add_self_loops=False).eval()
    out = conv((x_src, x_dst), only)
    m = conv.messages
    assert m.payload_bits.shape == (1,) and m.sent.shape == (1, 3, 5) and m.elements == 15
    # what the target gets: g_r (zhat - o) with zhat = round(3 z) / 3 of the sender's z, plus the bias
    with torch.no_grad():
        _, z = conv.codec.encode(conv.lin(x_src[:1]).view(1, 3, 5))
        zhat = torch.round(z * 3) / 3
    assert torch.equal(m.sent, torch.round(z * 3).long())
    assert torch.equal(m.payload_bits, torch.floor(torch.log2(m.sent.double() + 1)).sum((1, 2)).float())
    got = (out[0] - conv.bias).view(3, 5)
    torch.testing.assert_close(got, conv.codec.decode(zhat[0]), rtol=0, atol=1e-6)
    assert not torch.allclose(got, conv.codec.decode(z[0]), atol=1e-3)  # not the sender's own value
    # the same index pair on a plain graph: a self-loop, free, read without the channel (plus one
    # link 1 -> 2, which is all that is counted)
    plain = conv(x_src, torch.tensor([[0, 1], [0, 2]]))
    assert conv.messages.payload_bits.numel() == 1 and conv.messages.sent.shape[0] == 1
    torch.testing.assert_close((plain[0] - conv.bias).view(3, 5), conv.codec.decode(z[0]), rtol=0, atol=1e-6)


def test_a_graph_of_self_loops_only_sends_nothing_in_eval_mode():
    """No link at all (every edge a self-loop): nothing crosses the channel and no bits are counted,
    in training and in eval mode (the bit accounting of an empty link set)."""
    x, _, _ = _bipartite()
    conv = _conv(DiscreteChannel(4), add_self_loops=False)
    conv(x, torch.tensor([[0], [0]]))  # training: fine
    assert conv.messages.elements == 0
    conv.eval()
    conv(x, torch.tensor([[0], [0]]))
    assert conv.messages.payload_bits.numel() == 0


def test_bipartite_counts_every_edge_plain_graph_skips_self_loops():
    x_src, x_dst, ei = _bipartite()
    conv = _conv(DiscreteChannel(8), add_self_loops=False).eval()
    conv((x_src, x_dst), ei)
    assert conv.messages.payload_bits.numel() == ei.shape[1]  # the three j == i edges included
    loops = int((ei[0] == ei[1]).sum())
    assert loops >= 3
    conv(x_src, ei)
    assert conv.messages.payload_bits.numel() == ei.shape[1] - loops


def test_bipartite_silent_channel_cuts_every_edge():
    """With the none channel every bipartite edge carries zeros, also j == i: a target's output is
    its bias alone (plain GATConv would read the sources' features)."""
    x_src, x_dst, ei = _bipartite()
    conv = _conv(NoneChannel(), add_self_loops=False).eval()
    out = conv((x_src, x_dst), ei)
    into = torch.unique(ei[1])
    torch.testing.assert_close(out[into], conv.bias.expand(len(into), -1), rtol=0, atol=0)
    assert conv.messages.payload_bits.numel() == ei.shape[1] and float(conv.messages.payload_bits.sum()) == 0.0


# -- faults on the links ------------------------------------------------------------------------------
@pytest.mark.parametrize("channel", [DiscreteChannel(8, dither="none"), RealChannel()], ids=["discrete", "real"])
def test_an_erased_link_reads_as_zeros_and_a_perfect_one_changes_nothing(graph, channel):
    from dcomm.link.faults import FaultConfig

    x, ei = graph
    links = ei.shape[1]
    clean = _conv(channel).eval()
    lost = _conv(channel, faults=FaultConfig(erase=1.0)).eval()
    out = lost(x, ei)
    assert lost.erased == links
    silent = torch.full((links, 3, 5), clean.codec.silent)  # every link's value: what decodes to zero
    clean.link_values = (torch.arange(links), silent)
    assert torch.equal(out, clean(x, ei))
    clean.link_values = None
    assert torch.equal(_conv(channel, faults=FaultConfig()).eval()(x, ei), clean(x, ei))


def test_nothing_crosses_an_erased_link_and_half_the_links_are_erased_at_rate_half(graph):
    from dcomm.link.faults import FaultConfig

    x, ei = graph
    conv = _conv(DiscreteChannel(8), faults=FaultConfig(erase=1.0)).eval()
    target = int(ei[1, 0])
    x2 = x.clone()
    others = torch.arange(40) != target
    x2[others] += torch.randn_like(x2[others]) * 3
    torch.manual_seed(5)
    a = conv(x, ei)[target]
    torch.manual_seed(5)
    assert torch.equal(a, conv(x2, ei)[target])
    half = _conv(DiscreteChannel(8), faults=FaultConfig(erase=0.5))
    torch.manual_seed(3)
    half(x, ei)
    assert 0.35 < half.erased / ei.shape[1] < 0.65
