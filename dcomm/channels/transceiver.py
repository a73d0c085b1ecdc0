r"""The sender/receiver codec around a channel, shared by the GAT and the RL agents.

A model computes a pre-activation ``a`` per message element; the codec turns it into what the
channel takes, and the channel's output back into features:

.. math::
    z = \sigma(g_s\, a + g_b\, b), \qquad u = \mathrm{unit\_to\_input}(z), \qquad
    r(\hat z) = g_r\, (\hat z - o)

for bounded channels (``input_kind`` ``"unit"``, or ``"logit"`` with ``logits="from_unit"``); a
real-valued channel gets ``a`` itself and its output is read as is; with ``logits="raw"`` a
``"logit"`` channel gets ``a`` as its logits (``channel.input_size(n)`` of them).

Why the gains: Adam moves each parameter by about the learning rate per step, so the sender gain
``g_s`` lets a projection spread ``z`` over ``[0, 1]`` (past the dither) within the training budget,
the bias gain ``g_b`` lets a length penalty move the per-element bias ``b`` fast enough to shorten
messages, and the receiver's centring ``o`` and gain ``g_r`` set the scale the next layer sees (see
``docs/design.md``). Parameters are per task, from its model config.
"""

from __future__ import annotations

from typing import Literal, Optional

import torch
from torch import Tensor, nn

from dcomm.channels import Channel
from dcomm.bits.priors import Prior, build_prior

LogitMode = Literal["from_unit", "raw"]


class Transceiver(nn.Module):
    """Sender and receiver ends of one channel.

    Args:
        channel: the channel the messages cross.
        sender_gain: ``g_s``.
        bias_shape: shape of the learned per-element bias ``b`` (None: no bias).
        bias_gain, bias_init: ``g_b`` and the initial ``g_b b`` (in units of pre-activation).
        receiver_gain, receiver_offset: ``g_r`` and ``o``.
        logits: how a ``"logit"`` channel is fed: ``"from_unit"`` (``channel.unit_to_input(z)``,
            one pre-activation per element) or ``"raw"`` (the pre-activations are the logits).
        prior_shape: the message's element shape; with it, and a channel that sends symbols, the
            codec holds the :class:`~dcomm.bits.priors.Prior` both ends code with (:attr:`prior`).
        prior, prior_decay, prior_contexts: the prior's kind (:data:`~dcomm.bits.priors.PRIOR_KINDS`), its
            ``decay`` and, for ``"side"``, its number of contexts.
        rate_prior: the kind of a second prior that the rate term trains against instead (None: the
            coder's own, :attr:`prior`); fitted alongside it, never used to code.

    Shapes: :meth:`encode` ``a`` ``(..., width)`` with ``width = sender_width(n)`` ->
    ``(u, own)``: ``u`` ``(..., channel.input_size(n))`` and ``own`` ``(..., n)``, the value a
    sender reads of its own message (``z``, or ``a`` for real-valued channels); :meth:`decode`
    ``(..., n)`` -> ``(..., n)``.
    """

    def __init__(self, channel: Channel, *, sender_gain: float = 1.0, bias_shape: Optional[tuple[int, ...]] = None,
                 bias_gain: float = 1.0, bias_init: float = 0.0, receiver_gain: float = 1.0,
                 receiver_offset: float = 0.0, logits: LogitMode = "from_unit",
                 prior_shape: Optional[tuple[int, ...]] = None, prior: str = "factorized",
                 prior_decay: float = 0.9, prior_contexts: int = 8, rate_prior: Optional[str] = None) -> None:
        super().__init__()
        if logits not in ("from_unit", "raw"):
            raise ValueError(f"logits must be 'from_unit' or 'raw', got {logits!r}")
        self.channel = channel
        self.sender_gain = float(sender_gain)
        self.bias_gain = float(bias_gain)
        self.receiver_gain = float(receiver_gain)
        self.receiver_offset = float(receiver_offset)
        self.logits = logits
        self.bias = (nn.Parameter(torch.full(bias_shape, bias_init / bias_gain)) if bias_shape is not None
                     else None)
        self.prior: Optional[Prior] = (build_prior(prior, channel, prior_shape, prior_decay, prior_contexts)
                                       if prior_shape is not None else None)
        self.rate_prior: Optional[Prior] = (build_prior(rate_prior, channel, prior_shape, prior_decay, prior_contexts)
                                            if prior_shape is not None and rate_prior not in (None, prior) else None)

    @property
    def priors(self) -> list[Prior]:
        """The coder's prior and the rate term's, if it has its own (fitted together)."""
        return [p for p in (self.prior, self.rate_prior) if p is not None]

    @property
    def raw(self) -> bool:
        """Whether the channel takes the pre-activations as they are."""
        kind = self.channel.input_kind
        return kind == "real" or (kind == "logit" and self.logits == "raw")

    def sender_width(self, n: int) -> int:
        """Pre-activations the model must compute for an ``n``-element message."""
        return self.channel.input_size(n) if self.raw else n

    def encode(self, a: Tensor) -> tuple[Tensor, Tensor]:
        """``(u, own)`` for pre-activations ``a`` (see the class docstring)."""
        if self.raw:
            return a, a
        pre = self.sender_gain * a
        if self.bias is not None:
            pre = pre + self.bias_gain * self.bias
        z = torch.sigmoid(pre)
        return self.channel.unit_to_input(z), z

    @property
    def silent(self) -> float:
        """The channel value the receiver end decodes to zero: what an erased message reads as."""
        return 0.0 if self.channel.input_kind == "real" else self.receiver_offset

    def decode(self, value: Tensor) -> Tensor:
        """Receiver: ``g_r (value - o)`` for bounded channels; real-valued channels' values as they are."""
        if self.channel.input_kind == "real":
            return value
        if self.receiver_offset:
            value = value - self.receiver_offset
        return value if self.receiver_gain == 1.0 else self.receiver_gain * value

    def extra_repr(self) -> str:
        return (f"sender_gain={self.sender_gain}, bias_gain={self.bias_gain}, receiver_gain={self.receiver_gain}, "
                f"receiver_offset={self.receiver_offset}, logits={self.logits!r}")
