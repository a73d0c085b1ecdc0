"""A GCN layer whose neighbours talk only through a channel."""

from __future__ import annotations

from typing import Optional

from torch import Tensor
from torch_geometric.nn import GCNConv
from torch_geometric.utils import is_sparse

from dcomm.channels import Channel
from dcomm.gnn.links import ChannelLinks, DitherScope, check_link_channel
from dcomm.link.faults import FaultConfig


class ChannelGCNConv(ChannelLinks, GCNConv):
    r""":class:`~torch_geometric.nn.conv.GCNConv` whose per-edge messages cross a channel.

    The sender ``j`` projects its features :math:`x_j = \Theta h_j` and sends them through
    ``channel``; the receiver ``i`` weighs the reconstruction :math:`\hat x_{j \to i}` by the
    normalised edge weight (a function of the graph alone, which both ends know) and sums:

    .. math::
        h'_i = b + \sum_{j \in \mathcal N(i) \cup \{i\}} \frac{e_{j,i}}{\sqrt{\hat d_j \hat d_i}}\,
            \hat x_{j \to i}, \qquad \hat d_i = 1 + \sum_{j \in \mathcal N(i)} e_{j,i}.

    The self-loops that ``gcn_norm`` adds are not links: a node reads its own message
    :math:`\Theta h_i` (through the codec's own-value path, without the channel) at no cost. The
    sender and receiver ends are a :class:`~dcomm.channels.transceiver.Transceiver`, as in
    :class:`~dcomm.gnn.conv.ChannelGATConv`. With :class:`~dcomm.channels.RealChannel` the layer
    equals ``GCNConv`` with the same weights, bit for bit.

    Implemented through the ``message`` hook (:meth:`~dcomm.gnn.links.ChannelLinks.transmit`, then
    ``GCNConv.message`` applies the weight). ``GCNConv`` fuses message and aggregation
    (``message_and_aggregate``, a sparse matrix product that would bypass ``message``) when the
    adjacency is sparse: this layer turns the fused path off (``fuse = False``) and takes only an
    edge list, so every link's message goes through ``message``; ``cached=True`` caches the
    normalised edge list, which is the same path.

    Args:
        in_channels, out_channels, improved, cached, add_self_loops, normalize, bias, ...: as for ``GCNConv``.
        channel: the channel every link uses.
        dither, sender_gain, bias_gain, bias_init, receiver_gain, receiver_offset, prior, prior_decay,
            prior_contexts, rate_prior, faults: as for :class:`~dcomm.gnn.conv.ChannelGATConv` (the codec
            holds a bias and a prior over each ``out_channels`` message).

    Shapes: ``x`` ``(N, in_channels)``, ``edge_index`` ``(2, E)`` (a tensor, not a sparse matrix),
    ``edge_weight`` ``(E,)`` (optional) -> ``(N, out_channels)``. After each forward,
    :attr:`messages` holds an :class:`~dcomm.gnn.links.EdgeMessages`; :attr:`link_eps` and
    :attr:`link_values` are the execution hooks of :class:`~dcomm.gnn.links.ChannelLinks`.
    """

    def __init__(
        self,
        in_channels: int,
        out_channels: int,
        channel: Channel,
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
        check_link_channel(channel, dither, "the GCN")
        super().__init__(in_channels, out_channels, **kwargs)
        self.fuse = False  # never message_and_aggregate: every message goes through message()
        self.init_links(channel, (out_channels,), dither=dither, sender_gain=sender_gain, bias_gain=bias_gain,
                        bias_init=bias_init, receiver_gain=receiver_gain, receiver_offset=receiver_offset,
                        prior=prior, prior_decay=prior_decay, prior_contexts=prior_contexts, rate_prior=rate_prior,
                        faults=faults)

    def forward(self, x: Tensor, edge_index: Tensor, edge_weight: Optional[Tensor] = None) -> Tensor:
        if is_sparse(edge_index):
            raise ValueError("ChannelGCNConv takes edge_index as a (2, E) tensor, not a sparse adjacency: "
                             "each link's message must cross the channel")
        self._bipartite = False  # GCNConv refuses a pair of node sets
        return super().forward(x, edge_index, edge_weight)

    def message(self, x: Tensor, edge_weight: Optional[Tensor], size: Optional[list[Optional[int]]],
                edge_index_i: Tensor, edge_index_j: Tensor) -> Tensor:
        return GCNConv.message(self, self.transmit(self.senders(x, size), edge_index_i, edge_index_j), edge_weight)


__all__ = ["ChannelGCNConv"]
