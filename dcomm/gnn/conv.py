"""A GAT layer whose neighbours talk only through a channel."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Literal, Optional

import numpy as np
import torch
from torch import Tensor
from torch_geometric.nn import GATConv

from dcomm.channels import Channel, Transmission
from dcomm.channels.transceiver import Transceiver
from dcomm.link.faults import FaultConfig, LinkFaults, torch_uniform
from dcomm.link.frames import arrives
from dcomm.bits.priors import Prior

DitherScope = Literal["edge", "node"]


@dataclass
class EdgeMessages:
    """What one forward pass sent over the real (non-self-loop) edges of a layer.

    :attr:`penalty` is the differentiable length penalty averaged over edges and elements
    (computed on first use, so a run without penalty does not pay for it);
    ``expected_bits`` and ``payload_bits`` are per edge (summed over the message elements);
    ``sent`` (what crossed the wire: symbols, or values of a real-valued channel, ``(E, ...)``) is
    kept in eval mode only, for wire encoding (:meth:`Channel.wire_bits`). With a ``prior``,
    :attr:`rate` is the differentiable expected entropy-coded bits per element under it (or under
    ``rate_prior``), averaged like the penalty, and :meth:`update_prior` fits the priors to these messages.
    """

    channel: Channel
    sender: Tensor  # the penalty's input on the real edges
    expected_bits: Optional[Tensor]
    payload_bits: Optional[Tensor]
    elements: int
    sent: Optional[Tensor] = None
    prior: Optional[Prior] = None
    value: Optional[Tensor] = None  # the channel's output (what the receiver rebuilt), for the rate
    eps: Optional[Tensor] = None  # the shared randomness, for a prior that codes given the dither
    context: Optional[Tensor] = None  # each receiver's own sender output, for a prior that needs it
    rate_prior: Optional[Prior] = None  # what the rate term trains against, if not the coder's prior

    @property
    def penalty(self) -> Tensor:
        if not self.sender.numel():
            return self.sender.new_zeros(())
        return self.channel.penalty(self.sender).mean()

    @property
    def rate(self) -> Tensor:
        prior = self.rate_prior or self.prior
        if prior is None or not self.sender.numel():
            return self.sender.new_zeros(())
        return prior.rate(self.channel, self.sender, self.value, self.context).mean()

    def update_prior(self) -> None:
        if self.sender.numel():
            for prior in (self.prior, self.rate_prior):
                if prior is not None:
                    prior.update(self.channel, self.sender, self.context)

    def prior_table(self) -> Tensor:
        """The coder's probabilities for :attr:`sent` (eval mode): ``(n, M)`` or ``(E, n, M)``."""
        assert self.prior is not None
        return self.prior.tables(self.eps, self.context)


class ChannelGATConv(GATConv):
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

    Implemented through the ``edge_update`` and ``message`` hooks: ``edge_update`` keeps only
    the receiver's term, ``message`` transmits and adds the sender's term from the
    reconstruction, then reuses ``GATConv.edge_update`` for the softmax and dropout.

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
        if not channel.differentiable and channel.input_kind == "logit":
            raise ValueError(f"channel {channel.label()!r} has no gradient; the GAT needs a differentiable channel")
        if dither not in ("edge", "node"):
            raise ValueError(f"dither must be 'edge' or 'node', got {dither!r}")
        super().__init__(in_channels, out_channels, heads=heads, **kwargs)
        self.channel = channel
        self.dither = dither
        self.codec = Transceiver(channel, sender_gain=sender_gain, bias_shape=(heads, out_channels), bias_gain=bias_gain,
                           bias_init=bias_init, receiver_gain=receiver_gain, receiver_offset=receiver_offset,
                           prior_shape=(heads, out_channels), prior=prior, prior_decay=prior_decay,
                           prior_contexts=prior_contexts, rate_prior=rate_prior)
        self.messages: Optional[EdgeMessages] = None
        #: execution hooks (None in training): the links' shared noise, and ``(rows, values)`` of links
        #: whose received values replace what the channel computed here
        self.link_eps: Optional[Tensor] = None
        self.link_values: Optional[tuple[Tensor, Tensor]] = None
        self.faults = faults if faults is not None and faults.active else None
        self.fault_uniform: Optional[Callable[[int], np.ndarray]] = None  # None: torch's generator
        self.erased = 0  # links erased by the faults in the last forward
        self._alpha: Optional[Tensor] = None
        self._bipartite = False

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
    def _eps(self, shape: torch.Size, src: Tensor, device: torch.device) -> Optional[Tensor]:
        """One shared draw per sender, gathered onto its edges (``dither="node"``), else None."""
        if self.dither == "edge":
            return None
        num_nodes = int(src.max()) + 1 if src.numel() else 0
        eps = self.channel.shared_noise(torch.Size((num_nodes,)) + shape[1:], device)
        return None if eps is None else eps[src]

    def transmit(self, x_j: Tensor, dst: Tensor, src: Tensor) -> Tensor:
        """Send every link's message through the channel; a self-loop reads its own value."""
        u, own = self.codec.encode(x_j)
        if self._bipartite:  # source and target nodes are different sets: every edge is a link
            link = torch.ones_like(src, dtype=torch.bool)
        else:
            link = src != dst
        n = int(link.sum())
        prefix = bool(link[:n].all())  # GATConv appends the self-loops: links are a prefix, no gather
        u_link, src_link = (u[:n], src[:n]) if prefix else (u[link], src[link])
        eps = self.link_eps if self.link_eps is not None else self._eps(u_link.shape, src_link, u.device)
        sent = self.channel(u_link, eps)
        value = sent.value
        if self.link_values is not None:  # links whose values arrived from elsewhere (dcomm.tasks.cora.deploy)
            rows, received = self.link_values
            value = value.index_put((rows,), received)
        if self.faults is not None:  # an erased link reads as zeros at the receiver end
            ok = arrives(self.channel, sent.sent, LinkFaults(self.faults, uniform=self.fault_uniform or torch_uniform))
            value = torch.where(ok.view(-1, *[1] * (value.dim() - 1)).to(value.device), value,
                                value.new_tensor(self.codec.silent))
            self.erased = int((~ok).sum())
        if prefix:
            xhat = torch.cat([value, own[n:]])  # a self-loop reads its own value
        else:
            xhat = own.clone()
            xhat[link] = value
        self.messages = self._account(u_link, sent, self._context(u, src, dst, link, n, prefix))
        return self.codec.decode(xhat)

    def _context(self, u: Tensor, src: Tensor, dst: Tensor, link: Tensor, n: int, prefix: bool) -> Optional[Tensor]:
        """Each link's receiver's own sender output (from its self-loop), if the prior needs it."""
        if not any(p.needs_context for p in self.codec.priors):
            return None
        if self._bipartite:
            raise ValueError("model.prior=side needs each receiver's own message: not for bipartite layers")
        loops = ~link
        own = u.new_zeros((int(dst.max()) + 1 if dst.numel() else 0, *u.shape[1:]))
        own[src[loops]] = u[loops].detach()
        return own[dst[:n] if prefix else dst[link]]

    def _account(self, u: Tensor, sent: Transmission, context: Optional[Tensor] = None) -> EdgeMessages:
        elements = sent.value[0].numel() if sent.value.shape[0] else 0
        if self.training:  # bits are measured at evaluation; keep the training step lean
            return EdgeMessages(self.channel, u, None, None, elements, prior=self.codec.prior, value=sent.value,
                                eps=sent.eps, context=context, rate_prior=self.codec.rate_prior)
        with torch.no_grad():
            expected = self.channel.expected_bits(u).flatten(1).sum(-1)  # per link (no link: empty)
            payload = self.channel.payload_bits(sent).flatten(1).sum(-1)
        return EdgeMessages(self.channel, u, expected, payload, elements, sent.sent.detach(), self.codec.prior,
                            sent.value.detach(), None if sent.eps is None else sent.eps.detach(), context,
                            self.codec.rate_prior)
