"""The two-layer ChannelGAT and its config (``conf/model/gat.yaml``)."""

from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F

from dcomm.channels import DiscreteChannel, RealChannel
from dcomm.gnn import ChannelGAT, GATConfig


def _cfg(**kw):
    base = dict(name="gat", hidden=8, heads=8, out_heads=1, dropout=0.6, dither="edge", sender_gain=10.0,
                bias_gain=20.0, bias_init=0.0, receiver_gain=1.0, receiver_offset=0.0)
    return GATConfig(**{**base, **kw})


@pytest.mark.parametrize("bad, message", [
    (dict(hidden=0), "model.hidden must be an integer >= 1, got 0"),
    (dict(heads=0), "model.heads must be an integer >= 1, got 0"),
    (dict(dropout=1.0), "model.dropout must lie in [0, 1), got 1.0"),
    (dict(dither="x"), "model.dither must be one of edge, node; got 'x'"),
    (dict(sender_gain=0.0), "model.sender_gain must be a finite float > 0, got 0.0"),
])
def test_gat_config_ranges(bad, message):
    with pytest.raises(ValueError) as exc:
        _cfg(**bad)
    assert str(exc.value) == message


def test_norm_is_no_longer_an_option():
    with pytest.raises(TypeError):
        _cfg(norm=False)  # removed with the redesign (the codec replaced it)


def test_layers_share_the_channel_and_the_codec_settings():
    ch = DiscreteChannel(16)
    model = ChannelGAT(12, 3, ch, _cfg(heads=2, hidden=4, receiver_offset=0.0))
    for conv in (model.conv1, model.conv2):
        assert conv.channel is ch and conv.codec.channel is ch
        assert (conv.codec.sender_gain, conv.codec.bias_gain, conv.codec.receiver_gain,
                conv.codec.receiver_offset) == (10.0, 20.0, 1.0, 0.0)
    assert model.conv1.codec.bias.shape == (2, 4) and model.conv2.codec.bias.shape == (1, 3)
    g = torch.Generator().manual_seed(0)
    x, ei = torch.randn(30, 12, generator=g), torch.randint(0, 30, (2, 90), generator=g)
    model.eval()
    assert model(x, ei).shape == (30, 3)
    assert [m.elements for m in model.messages()] == [8, 3]
    # the penalty of the forward: the element-weighted mean of the layers' penalties
    pen = [m.penalty for m in model.messages()]
    torch.testing.assert_close(model.penalty(), (8 * pen[0] + 3 * pen[1]) / 11)
    with torch.no_grad():
        assert float(ChannelGAT(12, 3, RealChannel(), _cfg()).eval()(x, ei).abs().sum()) > 0


@pytest.fixture(scope="module")
def homophilous():
    """A small seeded homophilous graph (600 nodes, 7 classes, mean degree 10, 90% of edges within a class,
    32 features with a weak class signal), 140 training and 460 validation nodes: messages from neighbours
    are what makes it learnable in a few dozen epochs (with ``channel=none`` the layers stay near chance)."""
    from dcomm.graphs.synthetic import homophilous_graph

    g = homophilous_graph(600, 7, 10, 0.9, 32, 1.0, seed=0)
    perm = torch.randperm(600, generator=torch.Generator().manual_seed(1))
    g.train_mask, g.val_mask = (torch.zeros(600, dtype=torch.bool) for _ in range(2))
    g.train_mask[perm[:140]], g.val_mask[perm[140:]] = True, True
    return g


def _val_acc_after_training(model, g, lr: float, epochs: int = 40) -> float:
    opt = torch.optim.Adam(model.parameters(), lr=lr, weight_decay=5e-4)
    for _ in range(epochs):
        model.train()
        opt.zero_grad()
        F.cross_entropy(model(g.x, g.edge_index)[g.train_mask], g.y[g.train_mask]).backward()
        opt.step()
    model.eval()
    pred = model(g.x, g.edge_index).argmax(-1)
    return float((pred[g.val_mask] == g.y[g.val_mask]).float().mean())


def test_discrete_gat_learns_a_homophilous_graph(homophilous):
    """40 epochs of the discrete GAT (M=16) with a centred receiver (offset 0.5, which learns faster in
    the first epochs than the default offset 0) classify far above chance (1/7). (Learning Cora end to
    end is tests/tasks/test_cora.py's.)"""
    torch.manual_seed(0)
    model = ChannelGAT(homophilous.num_features, 7, DiscreteChannel(16), _cfg(receiver_offset=0.5))
    assert _val_acc_after_training(model, homophilous, lr=0.005) > 0.6


# -- GCN and GraphSAGE (conf/model/gcn.yaml, sage.yaml) -----------------------------------------------------
def _layers_cfg(name, **kw):
    from dcomm.gnn import GCNConfig, SAGEConfig

    base = dict(name=name, hidden=8, dropout=0.5, dither="edge", sender_gain=10.0, bias_gain=20.0, bias_init=0.0,
                receiver_gain=1.0, receiver_offset=0.0)
    if name == "sage":
        return SAGEConfig(**{**base, "message_size": 4, **kw})
    return GCNConfig(**{**base, **kw})


@pytest.mark.parametrize("name, bad, message", [
    ("gcn", dict(hidden=0), "model.hidden must be an integer >= 1, got 0"),
    ("gcn", dict(dither="x"), "model.dither must be one of edge, node; got 'x'"),
    ("sage", dict(message_size=0), "model.message_size must be null or an integer >= 1, got 0"),
    ("sage", dict(dropout=1.0), "model.dropout must lie in [0, 1), got 1.0"),
    ("sage", dict(prior="side"), "model.prior=side needs each receiver's own message, which model=sage does not "
                                 "send (its mean has no self-loops); use factorized or dithered"),
])
def test_gcn_and_sage_config_ranges(name, bad, message):
    with pytest.raises(ValueError) as exc:
        _layers_cfg(name, **bad)
    assert str(exc.value) == message


def test_a_key_of_another_model_is_a_one_line_error(dcomm_main, assert_one_line_error):
    proc = dcomm_main("model=gcn", "model.heads=4")
    assert proc.returncode == 2
    assert_one_line_error(proc, "model.heads", "GCNConfig")


def test_each_config_builds_its_model_and_the_gat_is_built_as_before():
    from dcomm.gnn import ChannelGCN, ChannelSAGE

    torch.manual_seed(0)
    direct = ChannelGAT(12, 3, RealChannel(), _cfg())
    torch.manual_seed(0)
    built = _cfg().build(12, 3, RealChannel())
    assert type(built) is ChannelGAT and list(built.state_dict()) == list(direct.state_dict())
    assert all(torch.equal(v, built.state_dict()[k]) for k, v in direct.state_dict().items())
    assert type(_layers_cfg("gcn").build(12, 3, RealChannel())) is ChannelGCN
    assert type(_layers_cfg("sage").build(12, 3, RealChannel())) is ChannelSAGE


@pytest.mark.parametrize("name, elements", [("gcn", [8, 3]), ("sage", [4, 4])])
def test_gcn_and_sage_layers_share_the_channel_and_account_like_the_gat(name, elements):
    ch = DiscreteChannel(16)
    model = _layers_cfg(name).build(12, 3, ch)
    for conv in (model.conv1, model.conv2):
        assert conv.channel is ch and conv.codec.channel is ch
        assert (conv.codec.sender_gain, conv.codec.bias_gain) == (10.0, 20.0)
    g = torch.Generator().manual_seed(0)
    x, ei = torch.randn(30, 12, generator=g), torch.randint(0, 30, (2, 90), generator=g)
    model.eval()
    assert model(x, ei).shape == (30, 3)
    assert [m.elements for m in model.messages()] == elements
    pen = [m.penalty for m in model.messages()]
    torch.testing.assert_close(model.penalty(), (elements[0] * pen[0] + elements[1] * pen[1]) / sum(elements))
    model.update_priors()  # fitted like the GAT's
    assert model.conv1.codec.prior.updates == 1


@pytest.mark.parametrize("name", ["gcn", "sage"])
def test_discrete_gcn_and_sage_learn_a_homophilous_graph(homophilous, name):
    """40 epochs of each layer's small model (M=16, a centred receiver) classify far above chance (1/7)."""
    cfg = _layers_cfg(name, hidden=16, message_size=16, receiver_offset=0.5,
                      receiver_gain=4.0) if name == "sage" else _layers_cfg(name, hidden=16, receiver_offset=0.5)
    torch.manual_seed(0)
    model = cfg.build(homophilous.num_features, 7, DiscreteChannel(16))
    assert _val_acc_after_training(model, homophilous, lr=0.01) > 0.6
