"""Two-layer graph networks whose neighbour messages cross a channel: the GAT of Velickovic et al.
(2018), the GCN of Kipf and Welling (2017) and GraphSAGE (mean) of Hamilton et al. (2017)."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Optional

import torch.nn.functional as F
from torch import Tensor, nn

from dcomm.channels import Channel
from dcomm.link.faults import FaultConfig
from dcomm.gnn.conv import ChannelGATConv
from dcomm.gnn.gcn import ChannelGCNConv
from dcomm.gnn.links import EdgeMessages
from dcomm.gnn.sage import ChannelSAGEConv

if TYPE_CHECKING:  # the configs build these models (their build()): no import back at run time
    from dcomm.gnn.config import GATConfig, GCNConfig, SAGEConfig


def codec_args(cfg: Any, faults: Optional[FaultConfig]) -> dict[str, Any]:
    """The link arguments every channel layer takes (:class:`~dcomm.gnn.links.ChannelLinks`), from a model config."""
    return dict(dither=cfg.dither, sender_gain=cfg.sender_gain, bias_gain=cfg.bias_gain, bias_init=cfg.bias_init,
                receiver_gain=cfg.receiver_gain, receiver_offset=cfg.receiver_offset, prior=cfg.prior,
                prior_decay=cfg.prior_decay, prior_contexts=cfg.prior_contexts, rate_prior=cfg.rate_prior,
                faults=faults)


class ChannelGNN(nn.Module):
    """``dropout -> conv1 -> activation -> dropout -> conv2``, both layers channel layers.

    A subclass sets :attr:`dropout`, ``conv1`` and ``conv2`` (layers with the
    :class:`~dcomm.gnn.links.ChannelLinks` hooks) and :attr:`activation`, which execution
    (:mod:`dcomm.tasks.cora.deploy`) applies between the layers too.

    Shapes: ``x`` ``(N, in_channels)``, ``edge_index`` ``(2, E)`` -> logits ``(N, classes)``.
    """

    dropout: float
    conv1: nn.Module
    conv2: nn.Module

    @staticmethod
    def activation(x: Tensor) -> Tensor:
        return F.relu(x)

    def forward(self, x: Tensor, edge_index: Tensor) -> Tensor:
        x = F.dropout(x, p=self.dropout, training=self.training)
        x = self.activation(self.conv1(x, edge_index))
        x = F.dropout(x, p=self.dropout, training=self.training)
        return self.conv2(x, edge_index)

    def messages(self) -> list[EdgeMessages]:
        """What each layer sent in the last forward pass."""
        return [m for m in (self.conv1.messages, self.conv2.messages) if m is not None]

    def penalty(self) -> Tensor:
        """Length penalty of the last forward, averaged over layers' edges and elements."""
        return self._mean("penalty")

    def rate(self) -> Tensor:
        """Expected entropy-coded bits per element of the last forward under the priors, averaged
        like :meth:`penalty` (0 for channels without an alphabet)."""
        return self._mean("rate")

    def update_priors(self) -> None:
        """Fit each layer's prior to the messages of the last forward."""
        for m in self.messages():
            m.update_prior()

    def _mean(self, key: str) -> Tensor:
        msgs = self.messages()
        total = sum(getattr(m, key) * m.elements for m in msgs)
        return total / max(sum(m.elements for m in msgs), 1)


class ChannelGAT(ChannelGNN):
    """``dropout -> ChannelGATConv(heads x hidden) -> ELU -> dropout -> ChannelGATConv(out_heads x classes)``.

    Both layers' neighbour messages cross ``channel`` (under ``faults``, if any); the first layer's
    message has ``heads * hidden`` elements per edge, the second ``out_heads * classes``.

    Shapes: ``x`` ``(N, in_channels)``, ``edge_index`` ``(2, E)`` -> logits ``(N, classes)``.
    """

    def __init__(self, in_channels: int, classes: int, channel: Channel, cfg: "GATConfig",
                 faults: Optional[FaultConfig] = None) -> None:
        super().__init__()
        self.dropout = cfg.dropout
        common = dict(channel=channel, dropout=cfg.dropout, **codec_args(cfg, faults))
        self.conv1 = ChannelGATConv(in_channels, cfg.hidden, heads=cfg.heads, **common)
        self.conv2 = ChannelGATConv(cfg.hidden * cfg.heads, classes, heads=cfg.out_heads, concat=False, **common)

    @staticmethod
    def activation(x: Tensor) -> Tensor:
        return F.elu(x)


class ChannelGCN(ChannelGNN):
    """``dropout -> ChannelGCNConv(hidden) -> ReLU -> dropout -> ChannelGCNConv(classes)``.

    The first layer's message has ``hidden`` elements per link, the second ``classes``.

    Shapes: ``x`` ``(N, in_channels)``, ``edge_index`` ``(2, E)`` -> logits ``(N, classes)``.
    """

    def __init__(self, in_channels: int, classes: int, channel: Channel, cfg: "GCNConfig",
                 faults: Optional[FaultConfig] = None) -> None:
        super().__init__()
        self.dropout = cfg.dropout
        common = dict(channel=channel, **codec_args(cfg, faults))
        self.conv1 = ChannelGCNConv(in_channels, cfg.hidden, **common)
        self.conv2 = ChannelGCNConv(cfg.hidden, classes, **common)


class ChannelSAGE(ChannelGNN):
    """``dropout -> ChannelSAGEConv(hidden) -> ReLU -> dropout -> ChannelSAGEConv(classes)``.

    Each layer's message is its senders' projected features, ``message_size`` elements per link
    (null: the layer's input width).

    Shapes: ``x`` ``(N, in_channels)``, ``edge_index`` ``(2, E)`` -> logits ``(N, classes)``.
    """

    def __init__(self, in_channels: int, classes: int, channel: Channel, cfg: "SAGEConfig",
                 faults: Optional[FaultConfig] = None) -> None:
        super().__init__()
        self.dropout = cfg.dropout
        common = dict(channel=channel, message_channels=cfg.message_size, **codec_args(cfg, faults))
        self.conv1 = ChannelSAGEConv(in_channels, cfg.hidden, **common)
        self.conv2 = ChannelSAGEConv(cfg.hidden, classes, **common)


__all__ = ["ChannelGAT", "ChannelGCN", "ChannelGNN", "ChannelSAGE", "codec_args"]
