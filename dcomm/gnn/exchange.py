r"""A channel layer's cut links between ranks: the channel's coded stream forward, 32-bit gradients back.

In partition-parallel training (:mod:`dcomm.tasks.cora.partitioned`) every rank runs each channel layer
over the whole graph's links, with the features of the nodes it does not hold at zero, so what it
computes is right exactly on the links whose sender it holds. :class:`CutExchange` is the layer's
:attr:`~dcomm.gnn.links.ChannelLinks.link_exchange` hook. For each peer rank :math:`q`, the links
:math:`j \to i` whose sender :math:`j` this rank holds and whose receiver :math:`i` rank :math:`q` holds
carry what the channel put on the wire (:attr:`~dcomm.channels.Transmission.sent`: the symbols, or a real
channel's values) to :math:`q` as one payload (:class:`~dcomm.gnn.cut_codec.CutCodec`: by default the
channel's entropy-coded stream under the layer's prior, preceded by its size); from each peer :math:`p`
it receives the payload of the links into its nodes, decodes it and rebuilds the values with
:meth:`~dcomm.channels.Channel.receive` and the links' dither, which every rank drew alike (the whole
layer's dither from the same seeded generator, then these links' rows). The rebuilt values replace the
rows this rank computed from zeros.

Backward, the received values' gradients (``float32``) go back to the ranks that sent them and enter
their senders' rows, so each rank's backward is its share of the single process's, through the same
straight-through channel: summed over ranks (the gradients' all-reduce), it is the gradient of one
process, to float rounding.

Bytes per layer, forward pass and rank pair (``c`` cut links, ``n`` elements a message): the stream
(kind :data:`FORWARD`: the channel's stream of the ``c`` messages, header included; ``train.wire=fixed``:
``c * n * itemsize``), and for a symbol stream its size (kind :data:`SIZE`, :data:`SIZE_BYTES`); per
training step backward ``c * n * 4`` (kind :data:`BACKWARD`).
"""

from __future__ import annotations

from typing import Optional

import torch
from torch import Tensor

from dcomm.bits.priors import Prior
from dcomm.channels import Channel, Transmission
from dcomm.gnn.cut_codec import SIZE_BYTES, CutCodec, read_size, size_bytes
from dcomm.link.gloo import GlooWire

FORWARD, SIZE, BACKWARD = "forward", "size", "backward"
#: the kinds of bytes counted, in the order of :mod:`dcomm.tasks.cora.partitioned`'s table
KINDS = (FORWARD, SIZE, BACKWARD)
TAGS = 3  # per layer: the stream, its gradients, its size


class CutLinks:
    """Which of a layer's links cross between this rank and each other one (rows in the layer's link order).

    Attributes:
        out_rows: peer -> the links whose sender this rank holds and whose receiver the peer holds.
        in_rows: peer -> the links whose receiver this rank holds and whose sender the peer holds.
        incoming: every row of :attr:`in_rows`, peers in order.
    """

    def __init__(self, owner: Tensor, rank: int, src: Tensor, dst: Tensor) -> None:
        send, recv = owner[src], owner[dst]
        peers = [q for q in range(int(owner.max()) + 1) if q != rank]
        rows = lambda a, b: torch.nonzero((send == a) & (recv == b)).squeeze(-1)  # noqa: E731
        self.out_rows = {q: r for q in peers if (r := rows(rank, q)).numel()}
        self.in_rows = {q: r for q in peers if (r := rows(q, rank)).numel()}
        self.incoming = (torch.cat(list(self.in_rows.values())) if self.in_rows
                         else torch.zeros(0, dtype=torch.long))
        self.links = int(src.numel())


class _Substitute(torch.autograd.Function):
    """Forward: ``value`` with the incoming rows replaced by ``received``. Backward: those rows' gradients
    to their senders' ranks, the gradients of this rank's outgoing rows from their receivers' ranks."""

    @staticmethod
    def forward(ctx, value: Tensor, received: Tensor, exchange: "CutExchange") -> Tensor:  # type: ignore[override]
        ctx.exchange = exchange
        return value.index_put((exchange.cut.incoming,), received)

    @staticmethod
    def backward(ctx, grad: Tensor) -> tuple[Tensor, None, None]:  # type: ignore[override]
        return ctx.exchange.backward(grad), None, None


class CutExchange:
    """The :attr:`~dcomm.gnn.links.ChannelLinks.link_exchange` of one layer on one rank.

    Args:
        wire: this rank's :class:`~dcomm.link.gloo.GlooWire`.
        owner: the rank of each node ``(N,)``.
        channel: the layer's channel (:meth:`~dcomm.channels.Channel.receive`).
        layer: the layer's index, which tags its messages.
        prior: the layer's coder prior (None: none), for the entropy-coded stream.
        wire: the payloads' format (``train.wire``: ``"coded"`` or ``"fixed"``, :class:`CutCodec`).

    The cut (:class:`CutLinks`) is found at the first call, from the layer's links, and kept.
    """

    def __init__(self, wire: GlooWire, owner: Tensor, channel: Channel, layer: int, prior: Optional[Prior] = None,
                 wire_format: str = "coded") -> None:
        self.wire, self.owner, self.channel, self.layer = wire, owner, channel, layer
        self.codec = CutCodec(channel, prior, wire_format)
        self.cut: Optional[CutLinks] = None
        self._shape: tuple[int, ...] = ()

    def __call__(self, sent: Transmission, value: Tensor, src: Tensor, dst: Tensor) -> Tensor:
        if self.cut is None:
            self.cut = CutLinks(self.owner, self.wire.rank, src, dst)
        elif self.cut.links != src.numel():
            raise RuntimeError(f"layer {self.layer}: {src.numel()} links, the cut was found on {self.cut.links}")
        cut, self._shape = self.cut, tuple(value.shape[1:])
        if not cut.out_rows and not cut.in_rows:  # one rank, or a part with no cut link
            return value
        symbols, eps, codec, tag = sent.sent, sent.eps, self.codec, TAGS * self.layer
        dither = lambda rows: None if eps is None else eps.index_select(0, rows)  # noqa: E731
        with self.wire.timed("codec"):
            payloads = {q: codec.encode(symbols.index_select(0, rows), dither(rows)) for q, rows in cut.out_rows.items()}
        works, sizes = [], {}
        for q, data in payloads.items():
            if codec.sized:
                sizes[q] = size_bytes(data.numel())
                works.append(self.wire.send(sizes[q], q, tag + 2, SIZE))
            works.append(self.wire.send(data, q, tag, FORWARD))
        elements = value[0].numel()
        if codec.sized:
            heads = {p: torch.empty(SIZE_BYTES, dtype=torch.uint8) for p in cut.in_rows}
            self.wire.wait([self.wire.recv(heads[p], p, tag + 2, SIZE) for p in cut.in_rows])
            lengths = {p: read_size(heads[p]) for p in cut.in_rows}
        else:
            lengths = {p: codec.size(rows.numel() * elements) for p, rows in cut.in_rows.items()}
        buffers = {p: torch.empty(lengths[p], dtype=torch.uint8) for p in cut.in_rows}
        works += [self.wire.recv(buffers[p], p, tag, FORWARD) for p in cut.in_rows]
        self.wire.wait(works)
        with self.wire.timed("codec"):
            received = torch.cat([
                self.channel.receive(codec.decode(buffers[p], (rows.numel(), *self._shape), dither(rows)), dither(rows))
                for p, rows in cut.in_rows.items()]).to(value.dtype) if cut.in_rows else value.new_zeros((0, *self._shape))
        return _Substitute.apply(value, received, self)

    def backward(self, grad: Tensor) -> Tensor:
        """The gradient of the layer's computed values from that of the substituted ones (see the module)."""
        cut = self.cut
        assert cut is not None
        grad = grad.contiguous()
        tag = TAGS * self.layer + 1
        works = [self.wire.send(grad.index_select(0, rows).float().contiguous().reshape(-1).view(torch.uint8),
                                p, tag, BACKWARD) for p, rows in cut.in_rows.items()]
        buffers = {q: torch.empty(rows.numel() * grad[0].numel() * 4, dtype=torch.uint8)
                   for q, rows in cut.out_rows.items()}
        works += [self.wire.recv(buffers[q], q, tag, BACKWARD) for q in cut.out_rows]
        self.wire.wait(works)
        out = grad.index_fill(0, cut.incoming, 0.0)  # those rows' values came from elsewhere
        for q, rows in cut.out_rows.items():
            out.index_add_(0, rows, buffers[q].view(torch.float32).reshape(rows.numel(), *grad.shape[1:]).to(out.dtype))
        return out


__all__ = ["BACKWARD", "CutExchange", "CutLinks", "FORWARD", "KINDS", "SIZE"]
