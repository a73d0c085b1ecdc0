"""A GraphSAGE (mean) layer whose neighbours talk only through a channel."""

from __future__ import annotations

from typing import Optional, Union

from torch import Tensor
from torch_geometric.nn import SAGEConv
from torch_geometric.nn.dense.linear import Linear
from torch_geometric.utils import is_sparse

from dcomm.channels import Channel
from dcomm.gnn.links import ChannelLinks, DitherScope, check_link_channel
from dcomm.link.faults import FaultConfig


class ChannelSAGEConv(ChannelLinks, SAGEConv):
    r""":class:`~torch_geometric.nn.conv.SAGEConv` (mean, ``project=True``) whose per-edge messages cross a channel.

    **What the message is.** ``SAGEConv`` aggregates its *input* features and applies
    :math:`W_l` after the mean, so a plain SAGE link would carry the whole input (on Cora's first
    layer, the 1433 word indicators). With ``project=True`` ``SAGEConv`` first maps every source node
    to :math:`p_j = \operatorname{ReLU}(W_p h_j + c)`; this layer sends that projected feature, and
    lets its width be chosen (``message_channels``, ``m``; ``SAGEConv`` fixes it to the input width):

    .. math::
        p_j = \operatorname{ReLU}(W_p h_j + c) \in \mathbb R^m, \qquad
        h'_i = W_l \frac{1}{|\mathcal N(i)|} \sum_{j \in \mathcal N(i)} \hat p_{j \to i} + W_r h_i,

    where :math:`\hat p_{j \to i}` is what the channel delivers of :math:`p_j` (through the
    :class:`~dcomm.channels.transceiver.Transceiver`, as in :class:`~dcomm.gnn.conv.ChannelGATConv`).
    The root term :math:`W_r h_i` reads the receiver's own (unprojected) features locally, never
    through the channel; the mean has no self-loops, and an edge :math:`i \to i` given in
    ``edge_index`` reads its own value at no cost (in a bipartite layer every edge is a link). With
    :class:`~dcomm.channels.RealChannel` and ``m`` equal to the input width the layer equals
    ``SAGEConv(project=True)`` with the same weights, bit for bit; with another ``m`` it computes what
    ``SAGEConv((m, in), out)`` computes on ``(p, h)``.

    Implemented through the ``message`` hook (:meth:`~dcomm.gnn.links.ChannelLinks.transmit`); the
    fused ``message_and_aggregate`` path of sparse adjacencies is turned off (``fuse = False``) and a
    sparse adjacency is refused, so every link's message goes through ``message``.

    Args:
        in_channels: input width, or ``(source, target)`` widths for a bipartite layer.
        out_channels: output width.
        channel: the channel every link uses.
        message_channels: ``m``, the projected message's width (None: the source input width, as
            ``SAGEConv(project=True)``).
        dither, sender_gain, bias_gain, bias_init, receiver_gain, receiver_offset, prior, prior_decay,
            prior_contexts, rate_prior, faults: as for :class:`~dcomm.gnn.conv.ChannelGATConv` (the codec
            holds a bias and a prior over each ``m``-element message); a ``"side"`` prior is not supported
            (the mean sends a node nothing of its own message to code its links given).
        **kwargs: ``normalize``, ``root_weight``, ``bias`` and the ``MessagePassing`` arguments of
            ``SAGEConv`` (``aggr`` is ``"mean"`` and ``project`` is ``True``).

    Shapes: ``x`` ``(N, in_channels)`` or a pair ``((N_s, in_s), (N_t, in_t))``, ``edge_index``
    ``(2, E)`` -> ``(N_t, out_channels)``. After each forward, :attr:`messages` holds an
    :class:`~dcomm.gnn.links.EdgeMessages`; :attr:`link_eps` and :attr:`link_values` are the execution
    hooks of :class:`~dcomm.gnn.links.ChannelLinks`.
    """

    def __init__(
        self,
        in_channels: Union[int, tuple[int, int]],
        out_channels: int,
        channel: Channel,
        message_channels: Optional[int] = None,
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
        for key in ("aggr", "project"):
            if key in kwargs:
                raise ValueError(f"ChannelSAGEConv fixes {key} (aggr='mean', project=True)")
        if "side" in (prior, rate_prior):
            raise ValueError("a side prior codes each link given the receiver's own message, which GraphSAGE's "
                             "mean (no self-loops) does not send")
        check_link_channel(channel, dither, "GraphSAGE")
        source, target = (in_channels, in_channels) if isinstance(in_channels, int) else in_channels
        width = source if message_channels is None else int(message_channels)
        super().__init__((width, target), out_channels, aggr="mean", project=True, **kwargs)
        if width != source:  # SAGEConv projects to its input width; the message is m wide
            self.lin = Linear(source, width, bias=True)
            self.lin.reset_parameters()
        self.in_channels = in_channels
        self.message_channels = width
        self.fuse = False  # never message_and_aggregate: every message goes through message()
        self.init_links(channel, (width,), dither=dither, sender_gain=sender_gain, bias_gain=bias_gain,
                        bias_init=bias_init, receiver_gain=receiver_gain, receiver_offset=receiver_offset,
                        prior=prior, prior_decay=prior_decay, prior_contexts=prior_contexts, rate_prior=rate_prior,
                        faults=faults)

    def forward(self, x: Union[Tensor, tuple[Tensor, Tensor]], edge_index: Tensor,
                size: Optional[tuple[int, int]] = None) -> Tensor:
        if is_sparse(edge_index):
            raise ValueError("ChannelSAGEConv takes edge_index as a (2, E) tensor, not a sparse adjacency: "
                             "each link's message must cross the channel")
        self._bipartite = isinstance(x, (tuple, list))
        return super().forward(x, edge_index, size)

    def message(self, x: Union[Tensor, tuple[Tensor, Optional[Tensor]]], size: Optional[list[Optional[int]]],
                edge_index_i: Tensor, edge_index_j: Tensor) -> Tensor:
        return self.transmit(self.senders(x, size), edge_index_i, edge_index_j)

    def __repr__(self) -> str:
        return (f"{type(self).__name__}({self.in_channels}, {self.out_channels}, "
                f"message_channels={self.message_channels})")


__all__ = ["ChannelSAGEConv"]
