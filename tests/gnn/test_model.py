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


def test_discrete_gat_learns_cora(cora):
    """60 epochs of the discrete GAT (M=16) with a centred receiver (offset 0.5, which learns faster in
    the first epochs than the default offset 0) classify Cora far above chance (1/7)."""
    torch.manual_seed(0)
    model = ChannelGAT(cora.num_features, 7, DiscreteChannel(16), _cfg(receiver_offset=0.5))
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
