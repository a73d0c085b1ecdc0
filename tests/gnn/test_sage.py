"""ChannelSAGEConv: SAGEConv(project=True) bit for bit with the real channel, the projected message of
its chosen width, the root term read locally, bipartite layers, the options it fixes."""

from __future__ import annotations

import pytest
import torch
from torch_geometric.nn import SAGEConv

from dcomm.channels import DiscreteChannel, NoneChannel, RealChannel
from dcomm.gnn import ChannelSAGEConv


@pytest.fixture
def graph():
    g = torch.Generator().manual_seed(0)
    x = torch.randn(40, 12, generator=g)
    ei = torch.randint(0, 40, (2, 200), generator=g)
    return x, ei[:, ei[0] != ei[1]]


@pytest.mark.parametrize("options", [{}, {"normalize": True}, {"root_weight": False}, {"bias": False}],
                         ids=["default", "normalize", "no-root", "no-bias"])
def test_real_channel_equals_sageconv_with_projection_bit_for_bit(graph, options):
    """Same seed, same weights (the layer initialises as SAGEConv does): the same output."""
    x, ei = graph
    torch.manual_seed(1)
    ref = SAGEConv(12, 7, project=True, **options)
    torch.manual_seed(1)
    conv = ChannelSAGEConv(12, 7, RealChannel(), **options)
    assert all(torch.equal(v, conv.state_dict()[k]) for k, v in ref.state_dict().items())
    assert torch.equal(conv(x, ei), ref(x, ei))
    assert conv.messages.elements == 12  # the projection keeps the input width


def test_a_narrower_message_is_sageconv_on_the_projection(graph):
    x, ei = graph
    conv = ChannelSAGEConv(12, 7, RealChannel(), message_channels=4).eval()
    assert conv.lin.weight.shape == (4, 12) and conv.lin_l.weight.shape == (7, 4) and conv.lin_r.weight.shape == (7, 12)
    ref = SAGEConv((4, 12), 7)
    ref.load_state_dict({k: v for k, v in conv.state_dict().items() if k.startswith(("lin_l", "lin_r"))})
    assert torch.equal(conv(x, ei), ref((conv.lin(x).relu(), x), ei))
    assert conv.messages.sent.shape == (ei.shape[1], 4)


def test_the_root_term_is_read_locally(graph):
    """With the none channel a node's output is lin_l's bias plus lin_r of its own features: the mean
    of what arrived is zero."""
    x, ei = graph
    conv = ChannelSAGEConv(12, 7, NoneChannel(), message_channels=4).eval()
    out = conv(x, ei)
    torch.testing.assert_close(out, conv.lin_l.bias + conv.lin_r(x), rtol=0, atol=1e-6)


def test_bipartite_layer_sends_every_edge_also_j_equals_i():
    g = torch.Generator().manual_seed(2)
    x_src, x_dst = torch.randn(30, 12, generator=g), torch.randn(20, 9, generator=g)
    ei = torch.stack([torch.randint(0, 30, (120,), generator=g), torch.randint(0, 20, (120,), generator=g)])
    ei = torch.cat([ei, torch.tensor([[0, 3, 7], [0, 3, 7]])], 1)
    torch.manual_seed(1)
    ref = SAGEConv((12, 9), 5, project=True)
    torch.manual_seed(1)
    conv = ChannelSAGEConv((12, 9), 5, RealChannel())
    assert torch.equal(conv((x_src, x_dst), ei), ref((x_src, x_dst), ei))
    conv = ChannelSAGEConv((12, 9), 5, DiscreteChannel(4), message_channels=3).eval()
    assert conv((x_src, x_dst), ei).shape == (20, 5)
    assert conv.messages.payload_bits.numel() == ei.shape[1]


def test_the_fused_path_is_off_and_the_fixed_options_are_refused(graph):
    x, ei = graph
    conv = ChannelSAGEConv(12, 7, DiscreteChannel(8))
    assert SAGEConv(12, 7).fuse and not conv.fuse
    adj_t = torch.sparse_coo_tensor(ei.flip(0), torch.ones(ei.shape[1]), (40, 40), check_invariants=True).coalesce()
    with pytest.raises(ValueError, match="not a sparse adjacency"):
        conv(x, adj_t)
    for bad in ({"aggr": "max"}, {"project": False}):
        with pytest.raises(ValueError, match="fixes"):
            ChannelSAGEConv(12, 7, DiscreteChannel(8), **bad)
