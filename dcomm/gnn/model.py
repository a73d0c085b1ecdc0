"""The two-layer GAT of Velickovic et al. (2018) with channel-limited messages."""

from __future__ import annotations

from typing import Optional

import torch.nn.functional as F
from torch import Tensor, nn

from dcomm.channels import Channel
from dcomm.link.faults import FaultConfig
from dcomm.gnn.conv import ChannelGATConv, EdgeMessages
from dcomm.gnn.config import GATConfig


class ChannelGAT(nn.Module):
    """``dropout -> ChannelGATConv(heads x hidden) -> ELU -> dropout -> ChannelGATConv(out_heads x classes)``.

    Both layers' neighbour messages cross ``channel`` (under ``faults``, if any); the first layer's
    message has ``heads * hidden`` elements per edge, the second ``out_heads * classes``.

    Shapes: ``x`` ``(N, in_channels)``, ``edge_index`` ``(2, E)`` -> logits ``(N, classes)``.
    """

    def __init__(self, in_channels: int, classes: int, channel: Channel, cfg: GATConfig,
                 faults: Optional[FaultConfig] = None) -> None:
        super().__init__()
        self.dropout = cfg.dropout
        common = dict(channel=channel, dropout=cfg.dropout, dither=cfg.dither, sender_gain=cfg.sender_gain,
                      bias_gain=cfg.bias_gain, bias_init=cfg.bias_init, receiver_gain=cfg.receiver_gain,
                      receiver_offset=cfg.receiver_offset, prior=cfg.prior,
                      prior_decay=cfg.prior_decay, prior_contexts=cfg.prior_contexts,
                      rate_prior=cfg.rate_prior, faults=faults)
        self.conv1 = ChannelGATConv(in_channels, cfg.hidden, heads=cfg.heads, **common)
        self.conv2 = ChannelGATConv(cfg.hidden * cfg.heads, classes, heads=cfg.out_heads, concat=False, **common)

    def forward(self, x: Tensor, edge_index: Tensor) -> Tensor:
        x = F.dropout(x, p=self.dropout, training=self.training)
        x = F.elu(self.conv1(x, edge_index))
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
