"""The common interface of every channel: what a sender puts in, what goes on the wire, what a receiver gets.

Callers (the GAT, the RL agents, the tasks, the report) use only this interface; none checks a
channel's class. A new channel subclasses :class:`Channel`, implements :meth:`~Channel.forward` and
:meth:`~Channel.payload_bits`, overrides what differs from the defaults below, and registers itself
with its config dataclass (:data:`dcomm.registry.CHANNELS`).
"""

from __future__ import annotations

import contextlib
import dataclasses
from abc import ABC, abstractmethod
from typing import Any, ClassVar, Iterator, Literal, Optional

import numpy as np
import torch
from torch import Tensor, nn

from dcomm.channels.noise import SharedNoise
from dcomm.bits.symbol_code import code_length
from dcomm.bits.framed import decode_body, decode_stream, encode_bodies, encode_stream, wire_bits_of
from dcomm.bits.ans import AnsCoder, EntropyCoder, stream_bits

InputKind = Literal["real", "unit", "logit"]
#: A longer symbol stream's framed bits are counted from its code lengths, its head round-tripped
ROUND_TRIP_ELEMENTS = 1 << 20


class Transmission:
    """One use of a channel.

    Attributes:
        value: what the receiver reconstructs, shape ``(..., n)``.
        symbols: the integers actually sent (``int64``, ``(..., n)``), or ``None`` for a
            real-valued channel. A channel may hand over its symbols as integral floats
            (``symbol_values``): they become ``int64`` on first use, so a training step that never
            reads them does not pay for the copy.
        eps: the shared randomness used (dither in units of the step, Gumbel noise, sampled bits),
            for replay; ``None`` if none.
        log_prob: log-probability of the sampled symbols summed over the last dim (``(...,)``),
            for stochastic channels trained by policy gradient; ``None`` otherwise.
    """

    __slots__ = ("value", "_symbols", "_symbol_values", "eps", "log_prob")

    def __init__(self, value: Tensor, symbols: Tensor | None = None, eps: Tensor | None = None,
                 log_prob: Tensor | None = None, *, symbol_values: Tensor | None = None) -> None:
        self.value, self.eps, self.log_prob = value, eps, log_prob
        self._symbols, self._symbol_values = symbols, symbol_values

    @property
    def symbols(self) -> Tensor | None:
        if self._symbols is None and self._symbol_values is not None:
            self._symbols, self._symbol_values = self._symbol_values.long(), None
        return self._symbols

    @property
    def sent(self) -> Tensor:
        """What crosses the wire: the symbols, or the values of a real-valued channel."""
        symbols = self.symbols
        return self.value if symbols is None else symbols

    def __repr__(self) -> str:
        return f"Transmission(value={tuple(self.value.shape)}, symbols={self.symbols is not None})"


class Channel(nn.Module, ABC):
    """Base class of all channels.

    A channel maps the sender's output ``u`` of shape ``(..., input_size(n))`` to a
    :class:`Transmission` whose ``value`` has shape ``(..., n)``.

    The interface:

    * **sender side**: :attr:`input_kind` says what the sender must emit (``"real"``: any float;
      ``"unit"``: values in ``[0, 1]``, e.g. a sigmoid; ``"logit"``: raw logits the channel samples
      from); :meth:`input_size` how many numbers for an ``n``-element message;
      :meth:`unit_to_input` turns unit-interval values into this channel's input (a codec that
      always emits ``[0, 1]`` values works with every bounded channel); :attr:`differentiable`
      whether gradients cross; :attr:`fixed_length` a message length the channel imposes.
    * **wire**: :attr:`alphabet_size` (``None`` for real-valued channels); :meth:`compress` /
      :meth:`decompress` turn what is sent into bytes and back; :meth:`wire_bits` counts the bytes
      after checking the round trip.
    * **accounting**: :meth:`payload_bits` (the thesis's count), :meth:`expected_bits`,
      :meth:`penalty` (differentiable, for ``loss.lam``).
    * **entropy coding** (channels with an alphabet): :meth:`symbol_probs` (the distribution of
      the sent symbol), :meth:`rate` (differentiable expected ``-log2 p(k)`` under a prior, for
      ``loss.rate``), :meth:`symbol_counts` (to fit a :class:`~dcomm.bits.priors.SymbolPrior`), and
      :meth:`entropy_compress` / :meth:`entropy_decompress` / :meth:`coded_bits` (a whole batch
      of messages as one stream of the channel's :class:`~dcomm.bits.ans.EntropyCoder`).
    * **state**: :meth:`get_state` / :meth:`set_state` (shared-noise stream positions, for
      checkpoints), :meth:`replay` (a fixed draw of the channel's randomness, for evaluations).
    * :meth:`label`: a short human name for tables and figures.
    """

    input_kind: ClassVar[InputKind] = "real"
    #: True when gradients flow from ``value`` back to the sender's input.
    differentiable: ClassVar[bool] = True
    #: Set by the registry: the channel's config-group name.
    registry_name: ClassVar[str] = ""

    @classmethod
    def from_config(cls, cfg: Any) -> "Channel":
        """Build from the config dataclass: every field but ``name`` is a keyword argument."""
        return cls(**{f.name: getattr(cfg, f.name) for f in dataclasses.fields(cfg) if f.name != "name"})

    # -- sender side ------------------------------------------------------------------------
    def input_size(self, n: int) -> int:
        """Number of sender outputs needed for an ``n``-element message."""
        return n

    def unit_to_input(self, z: Tensor) -> Tensor:
        """The channel input that sends unit-interval values ``z`` ``(..., n)``; identity by default."""
        return z

    @property
    def fixed_length(self) -> Optional[int]:
        """Message elements the channel imposes (e.g. RCL's bit count), or None: the model decides."""
        return None

    # -- the channel itself -----------------------------------------------------------------
    @abstractmethod
    def forward(self, u: Tensor, eps: Tensor | None = None) -> Transmission:
        """Send ``u`` through the channel (``eps``: the stored randomness of an earlier use, to replay it)."""

    def shared_noise(self, shape: torch.Size, device: torch.device) -> Optional[Tensor]:
        """Randomness for one use with messages of ``shape`` that both ends can draw ahead of time
        (the dither), to pass to :meth:`forward` as ``eps`` (e.g. one draw per sender, broadcast to its
        edges); None when the channel has none of that kind and draws what it needs itself."""
        return None

    def message_shape(self, u: Tensor) -> torch.Size:
        """Shape ``(..., n)`` of the message carried for sender output ``u``."""
        return u.shape

    # -- the two ends apart (execution: dcomm.deploy) -----------------------------------------
    def link_noise(self, shape: torch.Size | tuple[int, ...], noise: SharedNoise, index: int) -> Optional[Tensor]:
        """The randomness both ends of a link draw for its message number ``index`` from the link's
        ``noise`` (the dither), to pass to :meth:`forward` and :meth:`receive`; None for channels
        whose randomness stays with the sender (sampled bits, Gumbel noise) or that have none."""
        return None

    def receive(self, sent: Tensor, noise: Optional[Tensor]) -> Tensor:
        """Receiver: the value rebuilt from what crossed the wire (:attr:`Transmission.sent`) and the
        shared ``noise`` of :meth:`link_noise`; bit for bit the :attr:`Transmission.value` of the sender's use.
        Every channel says it (no default could be right for all: see :func:`check_wire_methods`)."""
        raise NotImplementedError(f"{type(self).__name__} must implement receive")

    # -- wire -------------------------------------------------------------------------------
    @property
    def alphabet_size(self) -> Optional[int]:
        """Symbols per message element, or None for a real-valued (or silent) channel."""
        return None

    #: the framed stream's format in words, for reports' captions (e.g. ``"big-endian float32"``)
    framed_format: ClassVar[str] = ""

    def compress(self, sent: Tensor) -> bytes:
        """Bytes that carry ``sent`` (:attr:`Transmission.sent`, any shape): the framed stream, whose
        bits are the ``framed_bits`` of every task. Every channel says it (:func:`check_wire_methods`):
        :class:`RealValued` for 32-bit floats, :class:`SymbolChannel` for the thesis code."""
        raise NotImplementedError(f"{type(self).__name__} must implement compress")

    def decompress(self, data: bytes, count: int) -> Tensor:
        """Inverse of :meth:`compress`: ``count`` elements, flattened (the receiver knows the shape)."""
        raise NotImplementedError(f"{type(self).__name__} must implement decompress")

    def compress_message(self, sent: Tensor) -> bytes:
        """One message's bytes without any stream header, for a frame that carries its own framing
        (:mod:`dcomm.link.frames`); :meth:`compress` by default."""
        return self.compress(sent)

    def compress_messages(self, sent: Tensor) -> list[bytes]:
        """:meth:`compress_message` of each row of ``sent`` ``(R, n)``."""
        return [self.compress_message(row) for row in sent]

    def decompress_message(self, data: bytes, count: int) -> Tensor:
        """Inverse of :meth:`compress_message` (``count`` elements); ``ValueError`` on bytes that are not one."""
        return self.decompress(data, count)

    def wire_bits(self, sent: Tensor) -> int:
        """Bits of :meth:`compress` of ``sent``, after decoding them back and checking they match."""
        data = self.compress(sent)
        back = self.decompress(data, sent.numel())
        if not torch.equal(back, sent.detach().reshape(-1).cpu().to(back.dtype)):
            raise RuntimeError(f"{type(self).__name__}: wire round trip failed")  # a bug, never a user error
        return 8 * len(data)

    # -- accounting -------------------------------------------------------------------------
    @abstractmethod
    def payload_bits(self, t: Transmission) -> Tensor:
        """Bits actually spent per element of ``t`` (the thesis's accounting), ``(..., n)``."""

    def expected_bits(self, u: Tensor) -> Tensor:
        """Exact expected payload bits per element for sender output ``u``, ``(..., n)``."""
        return self.payload_bits(self.forward(u))

    def penalty(self, u: Tensor) -> Tensor:
        """Differentiable per-element length penalty, ``(..., n)``; zero for fixed-length codes."""
        return u.new_zeros(self.message_shape(u))

    # -- entropy coding ---------------------------------------------------------------------
    #: The coder of :meth:`entropy_compress`.
    coder: ClassVar[EntropyCoder] = AnsCoder()

    @property
    def quantizer_step(self) -> Optional[float]:
        """The step ``d`` of a subtractively dithered uniform quantizer on ``[0, 1]`` (the symbol of
        ``z`` under dither ``eps`` is the cell of width ``d`` around ``(k - eps) d`` that holds ``z``),
        or None: what :class:`~dcomm.bits.priors.DitherPrior` needs."""
        return None

    @property
    def models_symbols(self) -> bool:
        """Whether the channel says how its symbols are distributed (overrides :meth:`symbol_probs`),
        which a prior needs to be trained against and fitted; a channel that does not still codes
        its symbols with Elias-gamma and Huffman."""
        return self.alphabet_size is not None and type(self).symbol_probs is not Channel.symbol_probs

    def symbol_probs(self, u: Tensor) -> Tensor:
        """Probability of each symbol for sender output ``u``, ``(*message_shape(u), M)``, under the
        channel's randomness (differentiable where the channel is); channels with an alphabet only."""
        raise NotImplementedError(f"{type(self).__name__} sends no symbols")

    def rate(self, u: Tensor, log2p: Tensor) -> Tensor:
        """Expected information ``-log2 p(k)`` per element, ``message_shape(u)``, of the symbol sent
        for ``u`` under a prior with log2-probabilities ``log2p`` ``(*element_shape, M)`` (broadcast over
        the leading dims); differentiable in ``u``."""
        return -(self.symbol_probs(u) * log2p).sum(-1)

    def symbol_counts(self, u: Tensor, element_ndim: int, weight: Optional[Tensor] = None) -> Tensor:
        """Expected count of each symbol per element, summed over all but the last ``element_ndim``
        dims of the message: ``(*element_shape, M)`` (no gradient); ``weight`` (the leading dims'
        shape) counts each message that many times (e.g. a sender's number of links)."""
        with torch.no_grad():
            probs = self.symbol_probs(u.detach())
            lead = probs.dim() - 1 - element_ndim
            if weight is not None:
                probs = probs * weight.to(probs).reshape(*weight.shape, *[1] * (element_ndim + 1))
            return probs.sum(tuple(range(lead))) if lead else probs

    def transmit_rows(self, u: Tensor, rows: Tensor, eps: Tensor | None = None, *,
                      value_only: bool = False) -> Transmission:
        """Send ``u[rows]``: one message per entry of ``rows`` from the sender outputs ``u`` ``(S, ...)``
        (a graph's senders, each on all its links), bit for bit :meth:`forward` of the gathered rows.
        A channel overrides it to do per sender what does not depend on the link (checks, transforms).
        ``value_only``: the caller reads only :attr:`Transmission.value` (a training step), so the
        channel may reuse the memory of its symbols and randomness and leave them out."""
        return self(u.index_select(0, rows), eps)

    def entropy_compress(self, sent: Tensor, table: Tensor) -> bytes:
        """One stream for the symbols ``sent`` ``(..., *element_shape)`` under the prior's ``table``
        (:meth:`~dcomm.bits.priors.Prior.tables`: ``(n, M)`` or ``(count, n, M)``, ``n = prod(element_shape)``)."""
        n = table.shape[-2]
        return self.coder.encode(sent.detach().reshape(-1, n).cpu().numpy(), table.detach().cpu().double().numpy())

    def entropy_decompress(self, data: bytes, table: Tensor) -> Tensor:
        """Inverse of :meth:`entropy_compress`: symbols ``(count, n)``."""
        return torch.from_numpy(self.coder.decode(data, table.detach().cpu().double().numpy()))

    def coded_bits(self, sent: Tensor, table: Tensor) -> int:
        """Bits of :meth:`entropy_compress`, after decoding the stream and checking it matches."""
        return stream_bits(sent, table, self.coder)

    # -- state ------------------------------------------------------------------------------
    def get_state(self) -> dict[str, Any]:
        """What a checkpoint must keep to continue the channel's randomness exactly (empty by default)."""
        return {}

    def set_state(self, state: dict[str, Any]) -> None:
        """Restore :meth:`get_state`; raises ``ValueError`` on a state of another kind of channel."""
        if state:
            raise ValueError(f"{type(self).__name__} keeps no state, got {sorted(state)}")

    @contextlib.contextmanager
    def replay(self, seed: int) -> Iterator[None]:
        """Inside, the channel draws the same randomness on every entry with the same ``seed``.

        Evaluations use it so that epochs are compared under the same noise. The default forks
        torch's global generator and seeds it (the generator is restored on exit); channels with
        their own noise streams also rewind them (see :class:`~dcomm.channels.DiscreteChannel`).
        """
        with torch.random.fork_rng():
            torch.manual_seed(seed)
            yield

    def label(self) -> str:
        """A short human name for reports, e.g. ``"M=16"``."""
        return self.registry_name or type(self).__name__

    def extra_repr(self) -> str:
        return f"input_kind={self.input_kind!r}"


class RealValued:
    """Wire methods of a channel whose :attr:`Transmission.sent` is the value itself: big-endian
    32-bit floats, received as they were sent."""

    framed_format = "big-endian float32, no header"

    def compress(self, sent: Tensor) -> bytes:
        return np.ascontiguousarray(sent.detach().cpu().numpy(), dtype=">f4").tobytes()

    def decompress(self, data: bytes, count: int) -> Tensor:
        out = torch.from_numpy(np.frombuffer(data, dtype=">f4").astype(np.float32))
        if out.numel() != count:
            raise ValueError(f"expected {count} floats, got {out.numel()}")
        return out

    def receive(self, sent: Tensor, noise: Optional[Tensor]) -> Tensor:
        return sent.float()


WIRE_METHODS = ("compress", "decompress", "receive")


def check_wire_methods(cls: type) -> None:
    """A channel class must say how its messages cross the wire and are rebuilt (:data:`WIRE_METHODS`)
    and describe its stream (``framed_format``): a default would report a wrong ``framed_bits`` or
    rebuild wrong values quietly. ``TypeError`` naming what is missing."""
    missing = [m for m in WIRE_METHODS if getattr(cls, m) is getattr(Channel, m)]
    if not getattr(cls, "framed_format", ""):
        missing.append("framed_format")
    if missing:
        raise TypeError(f"channel {cls.__name__} must define {', '.join(missing)} (subclass SymbolChannel for "
                        "integer symbols, or mix in RealValued for 32-bit floats; see docs/architecture.md)")


class SymbolChannel(Channel):
    """A channel that sends integer symbols in ``0..levels-1`` (``self.levels``) with the thesis's
    variable-length code: payload bits ``floor(log2(k + 1))`` per element, and on the wire the
    Elias-gamma stream of :func:`dcomm.bits.framed.encode_stream` (header, count and CRC32 included)."""

    levels: int
    framed_format = "Elias-gamma per element, 19-byte header with a CRC32"

    @property
    def alphabet_size(self) -> int:
        return self.levels

    def compress(self, sent: Tensor) -> bytes:
        return encode_stream(sent, self.levels)

    def decompress(self, data: bytes, count: int) -> Tensor:
        k, levels = decode_stream(data)
        if levels != self.levels or k.numel() != count:
            raise ValueError(f"stream of {k.numel()} symbols at {levels} levels, expected {count} at {self.levels}")
        return k

    def compress_message(self, sent: Tensor) -> bytes:
        """The message's Elias-gamma codes, zero padded to bytes (:func:`dcomm.bits.framed.encode_body`)."""
        return self.compress_messages(sent.reshape(1, -1))[0]

    def compress_messages(self, sent: Tensor) -> list[bytes]:
        return encode_bodies(sent.detach().cpu().numpy().astype(np.int64), self.levels)

    def decompress_message(self, data: bytes, count: int) -> Tensor:
        return decode_body(data, count, self.levels)

    def receive(self, sent: Tensor, noise: Optional[Tensor]) -> Tensor:
        """The symbols as values (the Bernoulli channel's bits); channels that map them override it."""
        return sent.float()

    def wire_bits(self, sent: Tensor) -> int:
        """Bits of :meth:`compress` of ``sent``. Up to :data:`ROUND_TRIP_ELEMENTS` elements the stream is
        encoded and decoded back; a longer one is counted from its code lengths
        (:func:`~dcomm.bits.framed.wire_bits_of`, exact), after the first :data:`ROUND_TRIP_ELEMENTS`
        elements' own stream was encoded, decoded back and found to take that count too."""
        if sent.numel() <= ROUND_TRIP_ELEMENTS or type(self).compress is not SymbolChannel.compress:
            return super().wire_bits(sent)
        head = sent.detach().reshape(-1)[:ROUND_TRIP_ELEMENTS]
        if super().wire_bits(head) != wire_bits_of(head):
            raise RuntimeError(f"{type(self).__name__}: framed stream length differs from its code lengths")
        return wire_bits_of(sent)

    def payload_bits(self, t: Transmission) -> Tensor:
        assert t.symbols is not None
        return code_length(t.symbols + 1).float()


class _StraightThrough(torch.autograd.Function):
    """``value`` forward, ``d value / d u = 1`` backward (no kernel in either direction)."""

    @staticmethod
    def forward(ctx, u: Tensor, value: Tensor) -> Tensor:  # type: ignore[override]
        return value.view_as(value)

    @staticmethod
    def backward(ctx, grad: Tensor) -> tuple[Tensor, None]:  # type: ignore[override]
        return grad, None


class _GatherStraightThrough(torch.autograd.Function):
    """``value`` forward; backward, the gradient of ``u.index_select(0, rows)`` (no ``(rows, ...)`` gather kept)."""

    @staticmethod
    def forward(ctx, u: Tensor, rows: Tensor, value: Tensor) -> Tensor:  # type: ignore[override]
        ctx.save_for_backward(rows)
        ctx.shape = u.shape
        return value.view_as(value)

    @staticmethod
    def backward(ctx, grad: Tensor) -> tuple[Tensor, None, None]:  # type: ignore[override]
        (rows,) = ctx.saved_tensors
        return grad.new_zeros(ctx.shape).index_add_(0, rows, grad), None, None


def gather_straight_through(u: Tensor, rows: Tensor, value: Tensor) -> Tensor:
    """:func:`straight_through` of ``u.index_select(0, rows)`` to ``value`` (``(len(rows), ...)``) without
    the gather: its gradient reaches each row of ``u`` summed over the rows that read it."""
    return _GatherStraightThrough.apply(u, rows, value)


def straight_through(u: Tensor, value: Tensor) -> Tensor:
    """Exactly ``value`` in the forward pass (bit for bit), the gradient of ``u`` in the backward one
    (``u`` and ``value`` have the same shape)."""
    return _StraightThrough.apply(u, value)


def check_unit_interval(z: Tensor, name: str = "z") -> None:
    """Raise ``ValueError`` unless every entry of ``z`` lies in ``[0, 1]``."""
    if not z.numel():
        return
    lo, hi = (float(v) for v in torch.aminmax(z.detach()))
    if not (lo >= 0.0 and hi <= 1.0):  # also catches NaN, which aminmax propagates
        raise ValueError(
            f"{name} must lie in [0, 1] (apply a sigmoid in the sender); got range [{lo:.4g}, {hi:.4g}]"
        )
