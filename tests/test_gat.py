"""The channel GAT: equivalence with GATConv, no leak around the channel, gradients, accounting."""

from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F
from torch_geometric.nn import GATConv

from dcomm.channels import BernoulliChannel, DiscreteChannel, GumbelChannel, NoneChannel, RealChannel
from dcomm.gnn import ChannelGAT, ChannelGATConv, GATConfig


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
    out, k = conv(x, ei), conv.messages.symbols
    out2, k2 = conv(x2, ei), conv.messages.symbols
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
    assert torch.equal(m.payload_bits, (torch.floor(torch.log2(m.symbols.double() + 1))).sum((1, 2)).float())


def test_node_dither_broadcasts_one_message_per_sender(graph):
    x, ei = graph
    conv = _conv(DiscreteChannel(16), dither="node").eval()
    conv(x, ei)
    k = conv.messages.symbols
    src = ei[0]
    for s in src.unique()[:10]:
        rows = k[src == s]
        assert (rows == rows[0]).all()
    conv_e = _conv(DiscreteChannel(16), dither="edge").eval()
    conv_e(x, ei)
    ke = conv_e.messages.symbols
    s = src.bincount().argmax()
    assert not (ke[src == s] == ke[src == s][0]).all()


def test_penalty_gradient_lowers_sender_bias(graph):
    x, ei = graph
    conv = _conv(DiscreteChannel(16))
    conv(x, ei)
    conv.messages.penalty.backward()
    assert (conv.msg_bias.grad > 0).all()  # descending the penalty lowers z everywhere


def _cfg(**kw):
    base = dict(name="gat", hidden=8, heads=8, out_heads=1, dropout=0.6, dither="edge", sender_gain=10.0,
                bias_gain=20.0, bias_init=0.0, receiver_gain=1.0, receiver_offset=0.5, norm=False)
    return GATConfig(**{**base, **kw})


@pytest.mark.parametrize("bad", [dict(hidden=0), dict(dropout=1.0), dict(dither="x"), dict(sender_gain=0.0)])
def test_gat_config_ranges(bad):
    with pytest.raises(ValueError, match="model."):
        _cfg(**bad)


def test_discrete_gat_learns_cora(cora):
    """60 epochs of the default discrete GAT (M=16) classify Cora far above chance (1/7)."""
    torch.manual_seed(0)
    model = ChannelGAT(cora.num_features, 7, DiscreteChannel(16), _cfg())
    opt = torch.optim.Adam(model.parameters(), lr=0.005, weight_decay=5e-4)
    for _ in range(60):
        model.train()
        opt.zero_grad()
        F.cross_entropy(model(cora.x, cora.edge_index)[cora.train_mask], cora.y[cora.train_mask]).backward()
        opt.step()
    model.eval()
    pred = model(cora.x, cora.edge_index).argmax(-1)
    acc = float((pred[cora.val_mask] == cora.y[cora.val_mask]).float().mean())
    assert acc > 0.7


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
    value = conv.receive(sent.value)
    assert torch.allclose(value, 2.0 * (sent.value - offset))
    assert abs(float(value.mean()) + 2.0 * offset) < 0.01
