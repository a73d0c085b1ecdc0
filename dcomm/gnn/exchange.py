r"""A channel layer's cut links between ranks: symbols forward as bytes, 32-bit gradients back.

In partition-parallel training (:mod:`dcomm.tasks.cora.partitioned`) every rank runs each channel layer
over the whole graph's links, with the features of the nodes it does not hold at zero, so what it
computes is right exactly on the links whose sender it holds. :class:`CutExchange` is the layer's
:attr:`~dcomm.gnn.links.ChannelLinks.link_exchange` hook. For each link :math:`j \to i` whose sender
:math:`j` this rank holds and whose receiver :math:`i` rank :math:`q` holds, it sends what the channel
put on the wire (:attr:`~dcomm.channels.Transmission.sent`: the symbols, or a real channel's values) to
:math:`q` as bytes (:func:`pack`); for each link into one of its nodes from a node of rank :math:`p`,
it receives those bytes from :math:`p` and rebuilds the value with
:meth:`~dcomm.channels.Channel.receive` and the link's dither, which every rank drew alike (the whole
layer's dither from the same seeded generator, then this link's row). The rebuilt values replace the
rows this rank computed from zeros.

Backward, the received values' gradients (``float32``) go back to the ranks that sent them and enter
their senders' rows, so each rank's backward is its share of the single process's, through the same
straight-through channel: summed over ranks (the gradients' all-reduce), it is the gradient of one
process, to float rounding.

Bytes per layer and step, ``c`` the cut links from rank ``q`` to rank ``p`` and ``n`` the elements of one
message: forward ``c * n * itemsize`` (:func:`wire_dtype`: 1 byte for at most 256 symbols, 2 for at most
32768, 4 beyond; 4 for a real channel's float32), backward ``c * n * 4``.
"""

from __future__ import annotations

from typing import Optional

import torch
from torch import Tensor

from dcomm.channels import Channel, Transmission
from dcomm.link.gloo import GlooWire

FORWARD, BACKWARD = "forward", "backward"


def wire_dtype(channel: Channel) -> torch.dtype:
    """The integer type a message element crosses as: the smallest that holds the channel's symbols, or
    ``float32`` for a channel without an alphabet (its values)."""
    levels = channel.alphabet_size
    if levels is None:
        return torch.float32
    if levels <= 256:
        return torch.uint8
    return torch.int16 if levels <= 1 << 15 else torch.int32


def pack(channel: Channel, sent: Tensor) -> Tensor:
    """``sent`` (symbols or values, any shape) as the ``uint8`` bytes that cross (native byte order: the
    ranks share one machine's)."""
    return sent.detach().to(wire_dtype(channel)).contiguous().reshape(-1).view(torch.uint8)


def unpack(channel: Channel, data: Tensor, shape: tuple[int, ...]) -> Tensor:
    """Inverse of :func:`pack`: the symbols (``int64``) or values (``float32``) of ``shape``."""
    out = data.view(wire_dtype(channel)).reshape(shape)
    return out.float() if channel.alphabet_size is None else out.long()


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
        channel: the layer's channel (:func:`pack` and :meth:`~dcomm.channels.Channel.receive`).
        layer: the layer's index, which tags its messages.

    The cut (:class:`CutLinks`) is found at the first call, from the layer's links, and kept.
    """

    def __init__(self, wire: GlooWire, owner: Tensor, channel: Channel, layer: int) -> None:
        self.wire, self.owner, self.channel, self.layer = wire, owner, channel, layer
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
        symbols = sent.sent
        works = [self.wire.send(pack(self.channel, symbols.index_select(0, rows)), q, 2 * self.layer, FORWARD)
                 for q, rows in cut.out_rows.items()]
        item = torch.empty(0, dtype=wire_dtype(self.channel)).element_size()
        buffers = {p: torch.empty(rows.numel() * value[0].numel() * item, dtype=torch.uint8)
                   for p, rows in cut.in_rows.items()}
        works += [self.wire.recv(buffers[p], p, 2 * self.layer, FORWARD) for p in cut.in_rows]
        for work in works:
            work.wait()
        eps = sent.eps
        received = torch.cat([self.channel.receive(unpack(self.channel, buffers[p], (rows.numel(), *self._shape)),
                                                   None if eps is None else eps.index_select(0, rows))
                              for p, rows in cut.in_rows.items()]).to(value.dtype) if cut.in_rows \
            else value.new_zeros((0, *self._shape))
        return _Substitute.apply(value, received, self)

    def backward(self, grad: Tensor) -> Tensor:
        """The gradient of the layer's computed values from that of the substituted ones (see the module)."""
        cut = self.cut
        assert cut is not None
        grad = grad.contiguous()
        tag = 2 * self.layer + 1
        works = [self.wire.send(grad.index_select(0, rows).float().contiguous().reshape(-1).view(torch.uint8),
                                p, tag, BACKWARD) for p, rows in cut.in_rows.items()]
        buffers = {q: torch.empty(rows.numel() * grad[0].numel() * 4, dtype=torch.uint8)
                   for q, rows in cut.out_rows.items()}
        works += [self.wire.recv(buffers[q], q, tag, BACKWARD) for q in cut.out_rows]
        for work in works:
            work.wait()
        out = grad.index_fill(0, cut.incoming, 0.0)  # those rows' values came from elsewhere
        for q, rows in cut.out_rows.items():
            out.index_add_(0, rows, buffers[q].view(torch.float32).reshape(rows.numel(), *grad.shape[1:]).to(out.dtype))
        return out


__all__ = ["BACKWARD", "CutExchange", "CutLinks", "FORWARD", "pack", "unpack", "wire_dtype"]
