"""A GAT layer whose neighbours talk only through a channel."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, Optional

import torch
from torch import Tensor
from torch_geometric.nn import GATConv

from dcomm.channels import Channel, DiscreteChannel, GumbelChannel

DitherScope = Literal["edge", "node"]


@dataclass
class EdgeMessages:
    """What one forward pass sent over the real (non-self-loop) edges of a layer.

    :attr:`penalty` is the differentiable length penalty averaged over edges and elements
    (computed on first use, so a run without penalty does not pay for it);
    ``expected_bits`` and ``payload_bits`` are per edge (summed over the message elements);
    ``symbols`` (``(E, heads, channels)``) is kept in eval mode only, for wire encoding.
    """

    channel: Channel
    sender: Tensor  # the penalty's input on the real edges
    expected_bits: Optional[Tensor]
    payload_bits: Optional[Tensor]
    elements: int
    symbols: Optional[Tensor] = None

    @property
    def penalty(self) -> Tensor:
        if not self.sender.numel():
            return self.sender.new_zeros(())
        return self.channel.penalty(self.sender).mean()


class ChannelGATConv(GATConv):
    r""":class:`~torch_geometric.nn.conv.GATConv` whose per-edge messages cross a channel.

    The sender ``j`` projects its features :math:`x_j = \Theta h_j` (``heads x channels``) and
    sends them through ``channel``; the receiver ``i`` only sees the reconstruction
    :math:`\hat x_{j \to i}` and computes both the attention and the aggregate from it:

    .. math::
        \alpha_{ij} = \operatorname{softmax}_j\big(\operatorname{LeakyReLU}(
            a_s^\top \hat x_{j\to i} + a_t^\top x_i)\big), \qquad
        h'_i = \textstyle\sum_{j \in \mathcal N(i) \cup \{i\}} \alpha_{ij}\, \hat x_{j\to i}.

    For ``input_kind == "unit"`` channels (discrete) the sender emits
    :math:`z = \sigma(x_j)`; for the Gumbel channel the logits over the ``M`` levels are
    :math:`-\tfrac12 ((z - l)/d)^2` around :math:`z`. A self-loop is not a link: a node reads
    its own message without the channel and it costs no bits. With
    :class:`~dcomm.channels.RealChannel` the layer equals ``GATConv`` with the same weights.

    Implemented through the ``edge_update`` and ``message`` hooks: ``edge_update`` keeps only
    the receiver's term, ``message`` transmits and adds the sender's term from the
    reconstruction, then reuses ``GATConv.edge_update`` for the softmax and dropout.

    Args:
        in_channels, out_channels, heads, concat, dropout, ...: as for ``GATConv``
            (``edge_dim`` is not supported).
        channel: the channel every edge uses.
        dither: ``"edge"`` (each edge its own link and dither, default) or ``"node"`` (one
            dithered message per sender, broadcast to all neighbours).

    Shapes: ``x`` ``(N, in_channels)``, ``edge_index`` ``(2, E)`` ->
    ``(N, heads * out_channels)`` if ``concat`` else ``(N, out_channels)``.
    After each forward, :attr:`messages` holds an :class:`EdgeMessages`.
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
        norm: bool = False,
        **kwargs,
    ) -> None:
        if kwargs.get("edge_dim") is not None:
            raise ValueError("ChannelGATConv does not support edge_dim")
        if not channel.differentiable and channel.input_kind == "logit":
            raise ValueError(f"{type(channel).__name__} has no gradient; the GAT needs a differentiable channel")
        if dither not in ("edge", "node"):
            raise ValueError(f"dither must be 'edge' or 'node', got {dither!r}")
        super().__init__(in_channels, out_channels, heads=heads, **kwargs)
        self.channel = channel
        self.dither = dither
        self.sender_gain = sender_gain
        self.bias_gain = bias_gain
        self.receiver_gain = receiver_gain
        self.receiver_offset = receiver_offset
        self.norm = (torch.nn.BatchNorm1d(heads * out_channels, affine=False, track_running_stats=False)
                     if norm and channel.input_kind != "real" else None)
        self.msg_bias = torch.nn.Parameter(torch.full((heads, out_channels), bias_init / bias_gain))
        self.messages: Optional[EdgeMessages] = None
        self._alpha: Optional[Tensor] = None

    def forward(self, x: Tensor, edge_index: Tensor, size=None, return_attention_weights=None):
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
        x_j: Tensor,
        alpha: Tensor,
        index: Tensor,
        ptr: Optional[Tensor],
        size_i: Optional[int],
        edge_index_i: Tensor,
        edge_index_j: Tensor,
    ) -> Tensor:
        xhat = self.transmit(x_j, edge_index_i, edge_index_j)
        sender_term = (xhat * self.att_src).sum(dim=-1)
        alpha = GATConv.edge_update(self, sender_term, alpha, None, index, ptr, size_i)
        self._alpha = alpha
        return alpha.unsqueeze(-1) * xhat

    # -- the channel ------------------------------------------------------------------------
    def _sender_input(self, x_j: Tensor) -> tuple[Tensor, Tensor]:
        """(channel input, also the penalty's input; the value a self-loop reads directly)."""
        if self.channel.input_kind == "real":
            return x_j, x_j
        if self.norm is not None:
            shape = x_j.shape
            x_j = self.norm(x_j.reshape(shape[0], -1)).view(shape)
        a = self.sender_gain * x_j + self.bias_gain * self.msg_bias
        z = torch.sigmoid(a)
        if isinstance(self.channel, GumbelChannel):
            grid = self.channel.grid
            logits = -0.5 * ((z.unsqueeze(-1) - grid) * (len(grid) - 1)) ** 2
            return logits.flatten(-2), z
        return z, z

    def receive(self, zhat: Tensor) -> Tensor:
        """Receiver's decoder: unit-interval values back to features, ``gain * (zhat - offset)``."""
        if self.channel.input_kind == "real":
            return zhat
        if self.receiver_offset:
            zhat = zhat - self.receiver_offset
        return zhat if self.receiver_gain == 1.0 else self.receiver_gain * zhat

    def _eps(self, shape: torch.Size, src: Tensor, device: torch.device) -> Optional[Tensor]:
        if self.dither == "edge" or not isinstance(self.channel, DiscreteChannel):
            return None
        num_nodes = int(src.max()) + 1 if src.numel() else 0
        return self.channel.draw_eps(torch.Size((num_nodes,)) + shape[1:], device)[src]

    def transmit(self, x_j: Tensor, dst: Tensor, src: Tensor) -> Tensor:
        u, own = self._sender_input(x_j)
        link = src != dst
        n = int(link.sum())
        prefix = bool(link[:n].all())  # GATConv appends the self-loops: links are a prefix, no gather
        u_link, src_link = (u[:n], src[:n]) if prefix else (u[link], src[link])
        sent = self.channel(u_link, self._eps(u_link.shape, src_link, u.device))
        if prefix:
            xhat = torch.cat([sent.value, own[n:]])  # a self-loop reads its own value
        else:
            xhat = own.clone()
            xhat[link] = sent.value
        self.messages = self._account(u_link, sent)
        return self.receive(xhat)

    def _account(self, u: Tensor, sent) -> EdgeMessages:
        elements = sent.value[0].numel() if sent.value.shape[0] else 0
        if self.training:  # bits are measured at evaluation; keep the training step lean
            return EdgeMessages(self.channel, u, None, None, elements)
        with torch.no_grad():
            expected = self.channel.expected_bits(u).reshape(u.shape[0], -1).sum(-1)
            payload = self.channel.payload_bits(sent).reshape(u.shape[0], -1).sum(-1)
        symbols = None if sent.symbols is None else sent.symbols.detach()
        return EdgeMessages(self.channel, u, expected, payload, elements, symbols)
