r"""What every channel layer shares: its links, the channel on them, their accounting and their hooks.

A message-passing layer computes a message per edge :math:`j \to i` from the sender's features. In a
channel layer the edges that join two different nodes are *links*: the sender's message crosses the
channel and the receiver only sees the reconstruction,

.. math::
    \hat x_{j \to i} = r\big(\mathrm{channel}(e(x_j))\big) \quad (j \ne i), \qquad
    \hat x_{i \to i} = r\big(e_{\mathrm{own}}(x_i)\big),

where :math:`e` and :math:`r` are the sender and receiver ends of a
:class:`~dcomm.channels.transceiver.Transceiver` and a self-loop reads the node's own value without the
channel, at no cost. In a bipartite layer (``x`` a pair) sources and targets are different nodes, so
every edge is a link. :class:`ChannelLinks` is the mixin that does this for
:class:`~dcomm.gnn.conv.ChannelGATConv`, :class:`~dcomm.gnn.gcn.ChannelGCNConv` and
:class:`~dcomm.gnn.sage.ChannelSAGEConv`: their ``message`` hooks call :meth:`ChannelLinks.transmit`
on the per-edge messages ``x_j``; after each forward :attr:`ChannelLinks.messages` holds an
:class:`EdgeMessages`.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Any, Callable, Literal, Optional

import numpy as np
import torch
from torch import Tensor

from dcomm.bits.priors import Prior
from dcomm.channels import Channel, Transmission
from dcomm.channels.transceiver import Transceiver
from dcomm.link.faults import FaultConfig, LinkFaults, torch_uniform
from dcomm.link.frames import arrives

DitherScope = Literal["edge", "node"]


@dataclass
class EdgeMessages:
    """What one forward pass sent over the real (non-self-loop) edges, the *links*, of a layer.

    Every link carries its sender's output: :attr:`nodes` holds one per sender ``(S, ...)`` and
    :attr:`src` each link's sender ``(L,)``, so what depends on the sender alone (the length
    penalty, a factorized prior's rate and fit, the expected bits) is computed once per sender and
    counted :attr:`weight` times, never as an ``(L, ...)`` tensor. :attr:`penalty` is the
    differentiable length penalty averaged over links and elements; with a ``prior``, :attr:`rate`
    is the differentiable expected entropy-coded bits per element under it (or under
    ``rate_prior``), averaged like the penalty, and :meth:`update_prior` fits the priors to these
    messages. In eval mode ``sent`` (what crossed the wire: symbols, or values of a real-valued
    channel, ``(L, ...)``) is kept for wire encoding (:meth:`Channel.wire_bits`), and
    :attr:`expected_bits` and :attr:`payload_bits` (per link, summed over the message elements) are
    computed on first use.
    """

    channel: Channel
    nodes: Tensor  # each sender's channel input (the penalty's input), (S, ...)
    src: Tensor  # each link's sender, (L,)
    elements: int
    sent: Optional[Tensor] = None
    prior: Optional[Prior] = None
    value: Optional[Tensor] = None  # the channel's output (what the receiver rebuilt), for the rate
    eps: Optional[Tensor] = None  # the shared randomness, for a prior that codes given the dither
    context: Optional[Tensor] = None  # each receiver's own sender output, for a prior that needs it
    rate_prior: Optional[Prior] = None  # what the rate term trains against, if not the coder's prior
    transmission: Optional[Transmission] = None  # eval mode: the channel's use, for the payload bits
    owned: Optional[Tensor] = None  # partition-parallel training: 1 for the senders this rank counts, 0 else

    @property
    def links(self) -> int:
        return int(self.src.numel())

    @cached_property
    def weight(self) -> Tensor:
        """Links of each sender, ``(S,)`` (float); with :attr:`owned`, only the senders this rank holds
        (the others 0), so :attr:`penalty` and a factorized :attr:`rate` are this rank's share of the
        whole graph's mean and the shares of all ranks sum to it."""
        weight = torch.bincount(self.src, minlength=self.nodes.shape[0]).to(self.nodes.dtype)
        return weight if self.owned is None else weight * self.owned

    @property
    def sender(self) -> Tensor:
        """Each link's sender output, ``(L, ...)`` (a gather: prefer :attr:`nodes` and :attr:`weight`)."""
        return self.nodes.index_select(0, self.src)

    def _per_link_mean(self, per_sender: Tensor) -> Tensor:
        """Mean over links and elements of a per-element value of each sender ``(S, ...)``."""
        total = (per_sender.reshape(per_sender.shape[0], -1).sum(1) * self.weight).sum()
        return total / (self.links * per_sender[0].numel())

    @property
    def penalty(self) -> Tensor:
        if not self.links:
            return self.nodes.new_zeros(())
        return self._per_link_mean(self.channel.penalty(self.nodes))

    @property
    def rate(self) -> Tensor:
        prior = self.rate_prior or self.prior
        if prior is None or not self.links:
            return self.nodes.new_zeros(())
        if prior.reads_value:
            return prior.rate(self.channel, None, self.value, self.context).mean()
        return self._per_link_mean(prior.rate(self.channel, self.nodes, None))

    def update_prior(self) -> None:
        if self.links:
            for prior in (self.prior, self.rate_prior):
                if prior is None:
                    continue
                if prior.needs_context:
                    prior.update(self.channel, self.sender, self.context)
                else:
                    prior.update(self.channel, self.nodes, None, self.weight)

    @cached_property
    def expected_bits(self) -> Tensor:
        """Exact expected payload bits of each link (eval mode)."""
        with torch.no_grad():
            per_sender = self.channel.expected_bits(self.nodes.detach())
            return per_sender.reshape(per_sender.shape[0], -1).sum(-1).index_select(0, self.src)

    @cached_property
    def payload_bits(self) -> Tensor:
        """Payload bits each link spent (eval mode)."""
        assert self.transmission is not None, "payload bits are counted in eval mode"
        with torch.no_grad():
            return self.channel.payload_bits(self.transmission).flatten(1).sum(-1)

    def prior_table(self) -> Tensor:
        """The coder's probabilities for :attr:`sent` (eval mode): ``(n, M)`` or ``(E, n, M)``."""
        assert self.prior is not None
        return self.prior.tables(self.eps, self.context)


def check_link_channel(channel: Channel, dither: str, layer: str) -> None:
    """Raise ``ValueError`` for a channel the layer cannot train through (no gradient to the sender) or
    an unknown dither scope; ``layer`` names the model in the message (``"the GAT"``)."""
    if not channel.differentiable and channel.input_kind == "logit":
        raise ValueError(f"channel {channel.label()!r} has no gradient; {layer} needs a differentiable channel")
    if dither not in ("edge", "node"):
        raise ValueError(f"dither must be 'edge' or 'node', got {dither!r}")


class ChannelLinks:
    r"""Mixin of a PyG ``MessagePassing`` layer whose per-edge messages cross a channel.

    The layer calls :meth:`init_links` after its own ``__init__``, sets :attr:`_bipartite` in its
    ``forward``, and its ``message`` hook takes ``propagate``'s node-level ``x`` (not the gathered
    ``x_j``) and calls :meth:`transmit` on :meth:`senders` of it, so the sender end runs once per
    node (the edge-list path: a layer whose PyG class fuses message and aggregation sets
    ``fuse = False``). The mixin's :meth:`aggregate` hook keeps PyG's output size.

    Attributes:
        channel: the channel every link uses; ``codec`` its :class:`~dcomm.channels.transceiver.Transceiver`.
        dither: ``"edge"`` (each link its own dither) or ``"node"`` (one dithered message per sender,
            broadcast to all its links; channels without a shared dither draw per link).
        messages: the :class:`EdgeMessages` of the last forward.
        link_eps: execution hook (:mod:`dcomm.tasks.cora.deploy`): the links' shared noise ``(L, ...)``.
        link_values: execution hook: ``(rows, values)`` of links whose received values replace what
            the channel computed here.
        link_exchange: partition-parallel training hook (:class:`dcomm.gnn.exchange.CutExchange`):
            ``(sent, value, src, dst) -> value``, the links' values with those of cut links whose sender
            another rank holds replaced by what arrived from it (and their gradients sent back).
        link_owned: partition-parallel training hook: ``(S,)`` 1 for the senders this rank holds, 0 else
            (:attr:`EdgeMessages.owned`).
        faults: bit flips and erasures on every link's frame (:mod:`dcomm.link.faults`); a link whose
            frame arrives changed is erased and its receiver reads what decodes to zero.
        fault_uniform: the faults' uniform draws (None: torch's generator); ``erased``: links erased
            in the last forward.
    """

    channel: Channel
    codec: Transceiver
    training: bool

    def init_links(self, channel: Channel, message_shape: tuple[int, ...], *, dither: DitherScope = "edge",
                   sender_gain: float = 1.0, bias_gain: float = 1.0, bias_init: float = 0.0,
                   receiver_gain: float = 1.0, receiver_offset: float = 0.5, prior: str = "factorized",
                   prior_decay: float = 0.9, prior_contexts: int = 8, rate_prior: Optional[str] = None,
                   faults: Optional[FaultConfig] = None) -> None:
        """Set up the codec over messages of ``message_shape`` (per edge) and the hooks; the
        arguments are the layer's (see :class:`~dcomm.channels.transceiver.Transceiver`)."""
        self.channel = channel
        self.dither = dither
        self.codec = Transceiver(channel, sender_gain=sender_gain, bias_shape=message_shape, bias_gain=bias_gain,
                                 bias_init=bias_init, receiver_gain=receiver_gain, receiver_offset=receiver_offset,
                                 prior_shape=message_shape, prior=prior, prior_decay=prior_decay,
                                 prior_contexts=prior_contexts, rate_prior=rate_prior)
        self.messages: Optional[EdgeMessages] = None
        self.link_eps: Optional[Tensor] = None
        self.link_values: Optional[tuple[Tensor, Tensor]] = None
        self.link_exchange: Optional[Callable[[Transmission, Tensor, Tensor, Tensor], Tensor]] = None
        self.link_owned: Optional[Tensor] = None
        self.faults = faults if faults is not None and faults.active else None
        self.fault_uniform: Optional[Callable[[int], np.ndarray]] = None
        self.erased = 0
        self._bipartite = False
        self._targets: Optional[int] = None

    def _send(self, u: Tensor, src: Tensor, value_only: bool) -> Transmission:
        """The channel's use on every link: per link (``dither="edge"``, or the execution hook's
        :attr:`link_eps`), or with ``dither="node"`` one dithered message per sender, the same on all its
        links (channels without a shared dither still draw per link)."""
        if self.link_eps is not None or self.dither == "edge":
            return self.channel.transmit_rows(u, src, self.link_eps, value_only=value_only)
        senders = int(src.max()) + 1 if src.numel() else 0
        eps = self.channel.shared_noise(torch.Size((senders,)) + u.shape[1:], u.device)
        if eps is None:
            return self.channel.transmit_rows(u, src, None, value_only=value_only)
        once = self.channel(u[:senders], eps)  # per sender, then onto its links
        value = once.value.index_select(0, src)
        if value_only:
            return Transmission(value=value)
        symbols = once.symbols
        return Transmission(value=value, symbols=None if symbols is None else symbols.index_select(0, src),
                            eps=eps.index_select(0, src))

    def senders(self, x: Any, size: Optional[list[Optional[int]]]) -> Tensor:
        """The source nodes' features of ``propagate``'s ``x`` (a tensor, or a pair: sources, targets);
        also notes the number of targets for :meth:`aggregate` (PyG infers it from gathered ``x_i``/``x_j``
        arguments, which a channel layer does not take: it gathers after its sender end)."""
        pair = isinstance(x, (tuple, list))
        source = x[0] if pair else x
        if size is not None and size[1] is not None:
            self._targets = size[1]
        elif pair:
            self._targets = x[1].size(0) if isinstance(x[1], Tensor) else None
        else:
            self._targets = source.size(0)
        return source

    def aggregate(self, inputs: Tensor, index: Tensor, ptr: Optional[Tensor] = None,
                  dim_size: Optional[int] = None) -> Tensor:
        """PyG's aggregation over the number of targets noted by :meth:`senders`."""
        return super().aggregate(inputs, index, ptr, dim_size if dim_size is not None else self._targets)  # type: ignore[misc]

    def transmit(self, x: Tensor, dst: Tensor, src: Tensor) -> Tensor:
        """Send every link's message through the channel; a self-loop reads its own value.

        The sender end runs once per sender (``x``'s rows), the channel once per link
        (:meth:`Channel.transmit_rows`).

        Args:
            x: each source node's pre-activations, ``(S, *message_shape)``.
            dst, src: each edge's receiver and sender, ``(E,)``.

        Returns:
            what each edge's receiver reads, decoded, ``(E, *message_shape)``.
        """
        self.messages = None  # the last forward's messages go before this one's are made
        u, own = self.codec.encode(x)  # per sender
        if self._bipartite:  # source and target nodes are different sets: every edge is a link
            link = torch.ones_like(src, dtype=torch.bool)
        else:
            link = src != dst
        n = int(link.sum())
        prefix = bool(link[:n].all())  # the PyG layers append their self-loops: links are a prefix, no gather
        src_link = src[:n] if prefix else src[link]
        # nothing reads the symbols or the dither then (an exchange sends the symbols)
        value_only = self.training and self.faults is None and self.link_exchange is None
        sent = self._send(u, src_link, value_only)
        value = sent.value
        if self.link_exchange is not None:  # cut links' values from the ranks that hold their senders
            value = self.link_exchange(sent, value, src_link, dst[:n] if prefix else dst[link])
        if self.link_values is not None:  # links whose values arrived from elsewhere (dcomm.tasks.cora.deploy)
            rows, received = self.link_values
            value = value.index_put((rows,), received)
        if self.faults is not None:  # an erased link reads as zeros at the receiver end
            ok = arrives(self.channel, sent.sent, LinkFaults(self.faults, uniform=self.fault_uniform or torch_uniform))
            value = torch.where(ok.view(-1, *[1] * (value.dim() - 1)).to(value.device), value,
                                value.new_tensor(self.codec.silent))
            self.erased = int((~ok).sum())
        if prefix:
            xhat = torch.cat([value, own.index_select(0, src[n:])])  # a self-loop reads its own value
        else:
            xhat = own.index_select(0, src)
            xhat[link] = value
        self.messages = self._account(u, src_link, sent, self._context(u, src, dst, link, n, prefix))
        return self.codec.decode(xhat)

    def _context(self, u: Tensor, src: Tensor, dst: Tensor, link: Tensor, n: int, prefix: bool) -> Optional[Tensor]:
        """Each link's receiver's own sender output (from its self-loop), if the prior needs it."""
        if not any(p.needs_context for p in self.codec.priors):
            return None
        if self._bipartite:
            raise ValueError("model.prior=side needs each receiver's own message: not for bipartite layers")
        loops = ~link
        own = u.new_zeros((int(dst.max()) + 1 if dst.numel() else 0, *u.shape[1:]))
        own[src[loops]] = u.detach().index_select(0, src[loops])
        return own[dst[:n] if prefix else dst[link]]

    def _account(self, u: Tensor, src: Tensor, sent: Transmission, context: Optional[Tensor] = None) -> EdgeMessages:
        elements = sent.value[0].numel() if sent.value.shape[0] else 0
        if self.training:  # bits are measured at evaluation; keep the training step lean
            reads_value = any(p.reads_value for p in self.codec.priors)  # only such a rate needs each link's value
            return EdgeMessages(self.channel, u, src, elements, prior=self.codec.prior,
                                value=sent.value if reads_value else None, context=context,
                                rate_prior=self.codec.rate_prior, owned=self.link_owned)
        return EdgeMessages(self.channel, u.detach(), src, elements, sent.sent.detach(), self.codec.prior,
                            sent.value.detach(), None if sent.eps is None else sent.eps.detach(), context,
                            self.codec.rate_prior, sent)


__all__ = ["ChannelLinks", "DitherScope", "EdgeMessages", "check_link_channel"]
