"""A GAT layer whose neighbours talk only through a channel."""

from __future__ import annotations

from typing import Optional

import torch
from torch import Tensor
from torch_geometric.nn import GATConv
from torch_geometric.typing import OptPairTensor

from dcomm.channels import Channel
from dcomm.gnn.links import ChannelLinks, DitherScope, EdgeMessages, check_link_channel
from dcomm.link.faults import FaultConfig


class ChannelGATConv(ChannelLinks, GATConv):
    r""":class:`~torch_geometric.nn.conv.GATConv` whose per-edge messages cross a channel.

    The sender ``j`` projects its features :math:`x_j = \Theta h_j` (``heads x channels``) and
    sends them through ``channel``; the receiver ``i`` only sees the reconstruction
    :math:`\hat x_{j \to i}` and computes both the attention and the aggregate from it:

    .. math::
        \alpha_{ij} = \operatorname{softmax}_j\big(\operatorname{LeakyReLU}(
            a_s^\top \hat x_{j\to i} + a_t^\top x_i)\big), \qquad
        h'_i = \textstyle\sum_{j \in \mathcal N(i) \cup \{i\}} \alpha_{ij}\, \hat x_{j\to i}.

    The sender and receiver ends are a :class:`~dcomm.channels.transceiver.Transceiver` (for bounded channels
    :math:`z = \sigma(g_s x_j + g_b b)`, the channel's input made from ``z``, and
    :math:`g_r (\hat z - o)` at the receiver). A self-loop is not a link: a node reads its own
    message without the channel and it costs no bits; in a bipartite graph (``x`` a pair) every
    edge is a link. With :class:`~dcomm.channels.RealChannel` the layer equals ``GATConv`` with the
    same weights.

    Implemented through the ``edge_update``, ``message`` and ``aggregate`` hooks: ``edge_update`` keeps only
    the receiver's term, ``message`` encodes once per sender and transmits (:meth:`~dcomm.gnn.links.ChannelLinks.transmit`, the links
    shared with the other channel layers) and adds the sender's term from the reconstruction, then
    reuses ``GATConv.edge_update`` for the softmax and dropout.

    Args:
        in_channels, out_channels, heads, concat, dropout, ...: as for ``GATConv``
            (``edge_dim`` is not supported).
        channel: the channel every edge uses.
        dither: ``"edge"`` (each edge its own link and dither, default) or ``"node"`` (one
            dithered message per sender, broadcast to all neighbours; channels without a shared
            dither draw per edge).
        sender_gain, bias_gain, bias_init, receiver_gain, receiver_offset, prior, prior_decay,
            prior_contexts, rate_prior: the codec's parameters (the codec holds a prior over each
            ``heads x out_channels`` message; a ``"side"`` prior codes each link given the receiver's
            own sender output, which needs the graph's self-loops: not bipartite).
        faults: bit flips and erasures on every link's frame (:mod:`dcomm.link.faults`); a link whose frame
            arrives changed is erased and its receiver reads zeros.

    Shapes: ``x`` ``(N, in_channels)``, ``edge_index`` ``(2, E)`` ->
    ``(N, heads * out_channels)`` if ``concat`` else ``(N, out_channels)``.
    After each forward, :attr:`messages` holds an :class:`EdgeMessages`. At execution
    (:mod:`dcomm.tasks.cora.deploy`), :attr:`link_eps` fixes the links' noise and :attr:`link_values`
    replaces the values of links whose messages arrived as bytes.
    """

    def __init__(
        self,
        in_channels: int,
        out_channels: int,
        channel: Channel,
        heads: int = 1,
        dither: DitherScope = "edge",
        sender_gain: float = 1.0,
        bias_gain: float = 1.0,
        bias_init: float = 0.0,
        receiver_gain: float = 1.0,
        receiver_offset: float = 0.5,
        prior: str = "factorized",
        prior_decay: float = 0.9,
        prior_contexts: int = 8,
        rate_prior: Optional[str] = None,
        faults: Optional[FaultConfig] = None,
        **kwargs,
    ) -> None:
        if kwargs.get("edge_dim") is not None:
            raise ValueError("ChannelGATConv does not support edge_dim")
        check_link_channel(channel, dither, "the GAT")
        super().__init__(in_channels, out_channels, heads=heads, **kwargs)
        self.init_links(channel, (heads, out_channels), dither=dither, sender_gain=sender_gain, bias_gain=bias_gain,
                        bias_init=bias_init, receiver_gain=receiver_gain, receiver_offset=receiver_offset,
                        prior=prior, prior_decay=prior_decay, prior_contexts=prior_contexts, rate_prior=rate_prior,
                        faults=faults)
        self._alpha: Optional[Tensor] = None

    def forward(self, x: Tensor, edge_index: Tensor, size=None, return_attention_weights=None):
        self._bipartite = isinstance(x, (tuple, list))
        out = super().forward(x, edge_index, size=size, return_attention_weights=return_attention_weights)
        if return_attention_weights:
            out, (ei, _) = out
            return out, (ei, self._alpha)
        return out

    def edge_update(
        self,
        alpha_j: Tensor,
        alpha_i: Optional[Tensor],
        edge_attr: Optional[Tensor],
        index: Tensor,
        ptr: Optional[Tensor],
        dim_size: Optional[int],
    ) -> Tensor:
        # The sender's term must come from what the receiver got; it is added in message().
        return alpha_i if alpha_i is not None else torch.zeros_like(alpha_j)

    def message(
        self,
        x: OptPairTensor,
        alpha: Tensor,
        index: Tensor,
        ptr: Optional[Tensor],
        size: Optional[list[Optional[int]]],
        edge_index_i: Tensor,
        edge_index_j: Tensor,
    ) -> Tensor:
        xhat = self.transmit(self.senders(x, size), edge_index_i, edge_index_j)
        sender_term = (xhat * self.att_src).sum(dim=-1)
        alpha = GATConv.edge_update(self, sender_term, alpha, None, index, ptr, self._targets)
        self._alpha = alpha
        return alpha.unsqueeze(-1) * xhat


__all__ = ["ChannelGATConv", "EdgeMessages"]
