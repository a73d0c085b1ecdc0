"""How one layer's messages on the cut links from one rank to another become bytes, and back.

:class:`CutCodec` is the format of :class:`~dcomm.gnn.exchange.CutExchange`'s forward payloads, one per
rank pair, layer and forward pass (``train.wire``):

* ``coded`` (default): the channel's own stream of those links' messages. For a channel with a prior
  (:attr:`~dcomm.channels.Channel.models_symbols`, the layer's coder prior) it is the entropy-coded
  stream (:meth:`~dcomm.channels.Channel.entropy_compress` under the prior's tables given the links'
  shared dither, :mod:`dcomm.bits.ans`); otherwise the framed stream
  (:meth:`~dcomm.channels.Channel.compress`, :mod:`dcomm.bits.framed`), which for a real-valued channel
  is its ``float32`` values. A symbol stream's length depends on the symbols, so it is preceded by its
  size (:data:`SIZE_BYTES`, counted apart); a real channel's is known to both ends.
* ``fixed``: each element as the smallest integer type that holds the alphabet (:func:`pack`), or a
  real channel's ``float32`` values: the size is known to both ends.

Both ends hold the same prior state (fitted from counts summed over the ranks, checked alike on every
rank after each update) and the same dither, so the receiver decodes the symbols that were sent.
"""

from __future__ import annotations

from typing import Optional

import torch
from torch import Tensor

from dcomm.bits.priors import Prior
from dcomm.channels import Channel

WIRE_FORMATS = ("coded", "fixed")
#: bytes of the size that precedes a symbol stream (``int32``, native order: the ranks share a machine)
SIZE_BYTES = 4


def wire_dtype(channel: Channel) -> torch.dtype:
    """The type an element crosses as with ``train.wire=fixed``: the smallest integer that holds the
    channel's symbols, or ``float32`` for a channel without an alphabet (its values)."""
    levels = channel.alphabet_size
    if levels is None:
        return torch.float32
    if levels <= 256:
        return torch.uint8
    return torch.int16 if levels <= 1 << 15 else torch.int32


def pack(channel: Channel, sent: Tensor) -> Tensor:
    """``sent`` (symbols or values, any shape) as fixed-width ``uint8`` bytes (native byte order)."""
    return sent.detach().to(wire_dtype(channel)).contiguous().reshape(-1).view(torch.uint8)


def unpack(channel: Channel, data: Tensor, shape: tuple[int, ...]) -> Tensor:
    """Inverse of :func:`pack`: the symbols (``int64``) or values (``float32``) of ``shape``."""
    out = data.view(wire_dtype(channel)).reshape(shape)
    return out.float() if channel.alphabet_size is None else out.long()


def _as_tensor(data: bytes) -> Tensor:
    return torch.frombuffer(bytearray(data), dtype=torch.uint8) if data else torch.zeros(0, dtype=torch.uint8)


class CutCodec:
    """One layer's payload format (see the module).

    Args:
        channel: the layer's channel.
        prior: the layer's coder prior (:attr:`~dcomm.channels.transceiver.Transceiver.prior`), or None.
        wire: ``"coded"`` or ``"fixed"``.

    Attributes:
        kind: what the bytes are: ``"entropy"``, ``"framed"`` or ``"fixed"``.
        sized: whether a payload is preceded by its size (its length depends on the symbols).
    """

    def __init__(self, channel: Channel, prior: Optional[Prior] = None, wire: str = "coded") -> None:
        if wire not in WIRE_FORMATS:
            raise ValueError(f"train.wire must be one of {', '.join(WIRE_FORMATS)}; got {wire!r}")
        self.channel, self.prior = channel, prior
        symbols = channel.alphabet_size is not None
        self.kind = "fixed" if wire == "fixed" else "entropy" if symbols and prior is not None else "framed"
        self.sized = self.kind != "fixed" and symbols

    def table(self, eps: Optional[Tensor]) -> Tensor:
        """The prior's coding tables for messages with dither ``eps`` (``(n, M)`` or ``(count, n, M)``)."""
        assert self.prior is not None
        return self.prior.tables(eps, None)

    def stream(self, sent: Tensor, eps: Optional[Tensor]) -> bytes:
        """The channel's stream of ``sent`` ``(count, *shape)`` (the links' symbols or values; ``eps`` their dither)."""
        if self.kind == "entropy":
            return self.channel.entropy_compress(sent, self.table(eps))
        return self.channel.compress(sent)

    def encode(self, sent: Tensor, eps: Optional[Tensor]) -> Tensor:
        """The payload of ``sent`` as ``uint8``; an unsized one has :meth:`size` bytes (checked)."""
        if self.kind == "fixed":
            return pack(self.channel, sent)
        data = _as_tensor(self.stream(sent, eps))
        if not self.sized and data.numel() != self.size(sent.numel()):
            raise RuntimeError(f"{type(self.channel).__name__}: a stream of {sent.numel()} values took "
                               f"{data.numel()} bytes, not {self.size(sent.numel())}")  # a bug, never a user error
        return data

    def size(self, elements: int) -> int:
        """Bytes of an unsized payload of ``elements`` message elements (both ends know it)."""
        assert not self.sized
        return elements * torch.empty(0, dtype=wire_dtype(self.channel)).element_size()

    def decode(self, data: Tensor, shape: tuple[int, ...], eps: Optional[Tensor]) -> Tensor:
        """Inverse of :meth:`encode`: the symbols (``int64``) or values (``float32``) of ``shape``."""
        if self.kind == "fixed":
            return unpack(self.channel, data, shape)
        raw = data.numpy().tobytes()
        if self.kind == "entropy":
            out = self.channel.entropy_decompress(raw, self.table(eps))
        else:
            out = self.channel.decompress(raw, int(torch.Size(shape).numel()))
        return out.reshape(shape)


def size_bytes(n: int) -> Tensor:
    """The size ``n`` as the :data:`SIZE_BYTES` bytes that precede a sized payload."""
    return torch.tensor([n], dtype=torch.int32).view(torch.uint8)


def read_size(data: Tensor) -> int:
    """Inverse of :func:`size_bytes`."""
    return int(data.view(torch.int32)[0])


__all__ = ["CutCodec", "SIZE_BYTES", "WIRE_FORMATS", "pack", "read_size", "size_bytes", "unpack", "wire_dtype"]
