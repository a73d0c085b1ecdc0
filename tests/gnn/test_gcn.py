"""ChannelGCNConv: GCNConv bit for bit with the real channel (its options, its cache), the edge-list path
always (never the fused sparse product), the normalised weight applied at the receiver."""

from __future__ import annotations

import pytest
import torch
from torch_geometric.nn import GCNConv

from dcomm.channels import DiscreteChannel, NoneChannel, RealChannel
from dcomm.gnn import ChannelGCNConv


@pytest.fixture
def graph():
    g = torch.Generator().manual_seed(0)
    x = torch.randn(40, 12, generator=g)
    ei = torch.randint(0, 40, (2, 200), generator=g)
    ei = ei[:, ei[0] != ei[1]]
    return x, ei, torch.rand(ei.shape[1], generator=g)


@pytest.mark.parametrize("options", [{}, {"improved": True}, {"add_self_loops": False}, {"cached": True},
                                     {"normalize": False}, {"bias": False}],
                         ids=["default", "improved", "no-loops", "cached", "unnormalized", "no-bias"])
def test_real_channel_equals_gcnconv_bit_for_bit(graph, options):
    x, ei, w = graph
    torch.manual_seed(1)
    ref = GCNConv(12, 15, **options)
    torch.manual_seed(1)
    conv = ChannelGCNConv(12, 15, RealChannel(), **options)
    conv.load_state_dict(ref.state_dict(), strict=False)
    for weight in (None, w):
        if options.get("cached"):  # a cache holds the first call's normalised edges: a fresh pair per call
            ref._cached_edge_index = conv._cached_edge_index = None
        assert torch.equal(conv(x, ei, weight), ref(x, ei, weight))
    if options.get("cached"):  # the second call reads the cache, through message() as well
        conv.messages = None
        assert torch.equal(conv(x, ei, w), ref(x, ei, w)) and conv.messages is not None


def test_the_fused_path_is_off_and_a_sparse_adjacency_is_refused(graph):
    """GCNConv's message_and_aggregate (a sparse product) would bypass message() and the channel."""
    x, ei, _ = graph
    conv = ChannelGCNConv(12, 15, DiscreteChannel(8))
    assert GCNConv(12, 15).fuse and not conv.fuse
    adj_t = torch.sparse_coo_tensor(ei.flip(0), torch.ones(ei.shape[1]), (40, 40), check_invariants=True).coalesce()
    with pytest.raises(ValueError, match="not a sparse adjacency"):
        conv(x, adj_t)


def test_the_receiver_applies_the_normalised_weight_to_what_arrived(graph):
    """Node i's output is sum_j w_ji xhat_j->i (+ its own value on the self-loop) + bias, with the
    weights of gcn_norm: the sender sends lin(x_j) unweighted."""
    from torch_geometric.nn.conv.gcn_conv import gcn_norm

    x, ei, _ = graph
    conv = ChannelGCNConv(12, 15, DiscreteChannel(8), receiver_offset=0.5).eval()
    out = conv(x, ei)
    m = conv.messages
    links = ei.shape[1]
    full, weight = gcn_norm(ei, None, 40)
    own = torch.sigmoid(conv.lin(x) + conv.codec.bias)  # sender_gain = bias_gain = 1
    xhat = conv.codec.decode(torch.cat([m.value, own]))  # the links' values, then each node's own
    expected = torch.zeros(40, 15).index_add_(0, full[1], weight[:, None] * xhat) + conv.bias
    torch.testing.assert_close(out, expected, rtol=0, atol=1e-6)
    assert full.shape[1] == links + 40 and torch.equal(full[:, :links], ei)  # links first, in their order


def test_a_node_without_neighbours_reads_its_own_message():
    x = torch.randn(5, 12)
    conv = ChannelGCNConv(12, 4, NoneChannel()).eval()
    out = conv(x, torch.tensor([[0, 1], [1, 0]]))
    ref = GCNConv(12, 4)
    ref.load_state_dict(conv.state_dict(), strict=False)
    torch.testing.assert_close(out[2:], ref(x, torch.zeros(2, 0, dtype=torch.long))[2:], rtol=0, atol=0)
