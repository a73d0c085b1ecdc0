r"""How a receiver reads its senders' messages: per-sender slots, or a pooling over any number of them.

What arrives at receiver ``i`` is ``r_i = [m_{i,1}, ..., m_{i,k}]`` ``(..., A, k n)`` (the topology's slots,
:mod:`dcomm.rl.topology`), with a mask ``heard`` ``(A, k)`` or ``(..., A, k)`` of the slots that hold a sender.
A receiver turns it into a fixed-width input of the action head, ``(..., A, width)``:

* :class:`Slots` (``slots``): ``r_i`` as it is, ``width = k n`` (each slot keeps its sender; for small fixed teams);
* :class:`MeanPool` (``mean``): the mean of the heard messages, ``width = n``;
* :class:`AttentionPool` (``attention``): one head of dot-product attention, the query of the receiver's own
  features ``h_i``, keys and values of each heard message:
  :math:`\sum_j \mathrm{softmax}_j(q_i \cdot k_j / \sqrt{d})\, v_j`, ``width = d``.

Both pools are invariant to the order of the senders, ignore the slots that hold none, and read zeros where a
receiver hears nobody; their width does not depend on ``k``, so one network reads any team size.

Example::

    >>> pool = build_receiver("mean", n=5, fan_in=3, features=16, agents=4, share=True)
    >>> pool(torch.randn(8, 4, 16), torch.randn(8, 4, 15), torch.ones(4, 3, dtype=torch.bool)).shape
    torch.Size([8, 4, 5])
"""

from __future__ import annotations

import math

import torch
from torch import Tensor, nn

from dcomm.rl.keys import RECEIVERS


class Receiver(nn.Module):
    """``forward(h, received, heard) -> (..., A, width)``; ``h`` ``(..., A, features)``, ``received``
    ``(..., A, k n)``, ``heard`` ``(A, k)`` or ``(..., A, k)`` bool."""

    width: int

    def __init__(self, n: int, fan_in: int) -> None:
        super().__init__()
        self.n, self.fan_in = int(n), int(fan_in)

    def slots(self, received: Tensor) -> Tensor:
        """``(..., A, k, n)``."""
        return received.unflatten(-1, (self.fan_in, self.n))


class Slots(Receiver):
    """Each sender in its own slot, as routed: ``width = k n``."""

    def __init__(self, n: int, fan_in: int) -> None:
        super().__init__(n, fan_in)
        self.width = self.fan_in * self.n

    def forward(self, h: Tensor, received: Tensor, heard: Tensor) -> Tensor:
        return received


class MeanPool(Receiver):
    """The mean of the heard messages (zeros where none is heard): ``width = n``."""

    def __init__(self, n: int, fan_in: int) -> None:
        super().__init__(n, fan_in)
        self.width = self.n

    def forward(self, h: Tensor, received: Tensor, heard: Tensor) -> Tensor:
        mask = heard.to(received.dtype).unsqueeze(-1)  # (..., A, k, 1)
        total = (self.slots(received) * mask).sum(-2)
        return total / mask.sum(-2).clamp_min(1.0)


class AgentLinear(nn.Module):
    """``(..., A, d_in) -> (..., A, d_out)``: one affine map for all agents (``share``) or one per agent."""

    def __init__(self, d_in: int, d_out: int, agents: int, share: bool) -> None:
        super().__init__()
        groups = 1 if share else agents
        bound = 1.0 / math.sqrt(d_in)  # nn.Linear's initial range
        self.weight = nn.Parameter(torch.empty(groups, d_in, d_out).uniform_(-bound, bound))
        self.bias = nn.Parameter(torch.empty(groups, d_out).uniform_(-bound, bound))

    def forward(self, x: Tensor, slots: bool = False) -> Tensor:
        """``x`` ``(..., A, d_in)``, or ``(..., A, k, d_in)`` with ``slots`` (the same map for each slot)."""
        if slots:
            return torch.einsum("...aki,aio->...ako", x, self.weight.expand(x.shape[-3], -1, -1)) \
                + self.bias.unsqueeze(-2)
        return torch.einsum("...ai,aio->...ao", x, self.weight.expand(x.shape[-2], -1, -1)) + self.bias


class AttentionPool(Receiver):
    """One attention head over the heard messages, queried by the receiver's features: ``width = d``."""

    def __init__(self, n: int, fan_in: int, features: int, agents: int, share: bool, dim: int) -> None:
        super().__init__(n, fan_in)
        self.width = int(dim)
        self.query = AgentLinear(features, dim, agents, share)
        self.key = AgentLinear(n, dim, agents, share)
        self.value = AgentLinear(n, dim, agents, share)

    def forward(self, h: Tensor, received: Tensor, heard: Tensor) -> Tensor:
        m = self.slots(received)  # (..., A, k, n)
        q = self.query(h).unsqueeze(-2)  # (..., A, 1, d)
        score = (q * self.key(m, slots=True)).sum(-1) / math.sqrt(self.width)  # (..., A, k)
        heard = heard.expand_as(score)
        weight = torch.softmax(score.masked_fill(~heard, torch.finfo(score.dtype).min), -1) * heard  # none: zeros
        return (weight.unsqueeze(-1) * self.value(m, slots=True)).sum(-2)


def build_receiver(kind: str, n: int, fan_in: int, features: int, agents: int, share: bool) -> Receiver:
    """The receiver named ``kind`` (one of :data:`RECEIVERS`); attention's width is ``features``."""
    if kind not in RECEIVERS:
        raise ValueError(f"model.receiver must be one of {', '.join(RECEIVERS)}; got {kind!r}")
    if kind == "slots":
        return Slots(n, fan_in)
    if kind == "mean":
        return MeanPool(n, fan_in)
    return AttentionPool(n, fan_in, features, agents, share, features)


__all__ = ["AgentLinear", "AttentionPool", "MeanPool", "RECEIVERS", "Receiver", "Slots", "build_receiver"]
