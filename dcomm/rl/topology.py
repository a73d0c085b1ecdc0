r"""Who hears whom in a team of ``A`` agents: :class:`Topology` (fixed) and :class:`Nearest` (by position).

A topology gives each receiver ``i`` the ``k`` senders it hears, ``s_{i,1..k}`` (``-1``: an empty slot), and
routes the decoded messages ``(..., A, n)`` to ``(..., A, k n)``: receiver ``i``'s senders' messages side by
side in that order, empty slots as zeros. :meth:`Topology.heard` says which slots hold a sender (the mask a
pooling receiver, :mod:`dcomm.rl.receivers`, reads).

* ``pairs``: agents ``2j`` and ``2j + 1`` hear each other;
* ``all``: every agent hears every other one, in index order;
* ``ring``: agent ``i`` hears ``i - 1`` and ``i + 1`` (mod ``A``), in that order (at ``A = 2``, the other one);
* ``knearest``: agent ``i`` hears the ``k`` others nearest to it at this step, nearest first (:class:`Nearest`;
  reads the agents' positions ``(..., A, d)``, so it needs an env that exposes them);
* ``graph``: explicit directed ``(sender, receiver)`` edges, in the order listed.

Example::

    >>> Topology.build("ring", 4).senders.tolist()
    [[3, 1], [0, 2], [1, 3], [2, 0]]
    >>> Topology.build("knearest", 4, k=2).route(torch.randn(8, 4, 5), positions=torch.randn(8, 4, 2)).shape
    torch.Size([8, 4, 10])
"""

from __future__ import annotations

from typing import Optional, Sequence

import torch
from torch import Tensor

from dcomm.rl.keys import TOPOLOGIES


class Topology:
    """A fixed topology: ``senders[i]`` are the ``k`` agents receiver ``i`` hears, in order (``-1``: none).

    Build one with :meth:`build` (or :meth:`pairs`, :meth:`all`, :meth:`ring`, :meth:`graph`); receivers of a
    graph with fewer than the largest in-degree get ``-1`` slots, read as zeros.
    """

    dynamic = False  #: whether who hears whom changes from step to step (it needs the agents' positions)

    def __init__(self, senders: Tensor) -> None:
        senders = torch.as_tensor(senders, dtype=torch.long)
        if senders.dim() != 2:
            raise ValueError(f"senders must be (agents, k), got shape {tuple(senders.shape)}")
        agents = senders.shape[0]
        if senders.numel() and (senders.min() < -1 or senders.max() >= agents):
            raise ValueError(f"senders must lie in -1..{agents - 1}")
        if (senders == torch.arange(agents).unsqueeze(1)).any():
            raise ValueError("an agent cannot hear itself through the channel")
        self._senders = senders
        self._agents, self._k = senders.shape
        self._padded = bool((senders < 0).any())

    @property
    def senders(self) -> Tensor:
        """``(A, k)`` long: receiver ``i``'s senders (``-1``: an empty slot)."""
        return self._senders

    @property
    def agents(self) -> int:
        return self._agents

    @property
    def fan_in(self) -> int:
        """``k``: messages each receiver reads."""
        return self._k

    @classmethod
    def pairs(cls, agents: int) -> "Topology":
        if agents < 2 or agents % 2:
            raise ValueError(f"topology pairs needs an even number of agents >= 2, got {agents}")
        return cls(torch.arange(agents).view(-1, 2).flip(-1).reshape(-1, 1))

    @classmethod
    def all(cls, agents: int) -> "Topology":
        if agents < 2:
            raise ValueError(f"topology all needs >= 2 agents, got {agents}")
        return cls(torch.tensor([[j for j in range(agents) if j != i] for i in range(agents)]))

    @classmethod
    def ring(cls, agents: int) -> "Topology":
        if agents < 2:
            raise ValueError(f"topology ring needs >= 2 agents, got {agents}")
        if agents == 2:
            return cls(torch.tensor([[1], [0]]))
        i = torch.arange(agents)
        return cls(torch.stack(((i - 1) % agents, (i + 1) % agents), -1))

    @classmethod
    def graph(cls, agents: int, edges: Sequence[Sequence[int]]) -> "Topology":
        heard: list[list[int]] = [[] for _ in range(agents)]
        for edge in edges:
            if len(edge) != 2 or not all(0 <= int(a) < agents for a in edge):
                raise ValueError(f"graph edges must be [sender, receiver] pairs of agents 0..{agents - 1}, got {edge}")
            sender, receiver = int(edge[0]), int(edge[1])
            if sender in heard[receiver]:
                raise ValueError(f"graph edge {[sender, receiver]} is listed twice")
            heard[receiver].append(sender)
        k = max(map(len, heard), default=0)
        if not k:
            raise ValueError("graph topology has no edges")
        return cls(torch.tensor([h + [-1] * (k - len(h)) for h in heard]))

    @classmethod
    def build(cls, kind: str, agents: int, edges: Optional[Sequence[Sequence[int]]] = None,
              k: Optional[int] = None) -> "Topology":
        """The topology named ``kind`` (one of :data:`TOPOLOGIES`; ``graph`` reads ``edges``, ``knearest`` ``k``)."""
        if kind not in TOPOLOGIES:
            raise ValueError(f"topology must be one of {', '.join(TOPOLOGIES)}; got {kind!r}")
        if kind == "graph":
            return cls.graph(agents, edges or [])
        if kind == "knearest":
            return Nearest(agents, k)
        return {"pairs": cls.pairs, "all": cls.all, "ring": cls.ring}[kind](agents)

    def senders_at(self, positions: Optional[Tensor] = None) -> Tensor:
        """``(A, k)`` (fixed) or ``(..., A, k)`` (by position): each receiver's senders now."""
        return self.senders

    def heard(self, positions: Optional[Tensor] = None) -> Tensor:
        """``(A, k)`` or ``(..., A, k)`` bool: which slots hold a sender."""
        return self.senders_at(positions) >= 0

    def route(self, value: Tensor, positions: Optional[Tensor] = None) -> Tensor:
        """``(..., A, n)`` received values -> ``(..., A, k * n)``: each receiver's senders, concatenated."""
        if value.shape[-2] != self.agents:
            raise ValueError(f"expected {self.agents} agents along dim -2, got shape {tuple(value.shape)}")
        index = self.senders.to(value.device)
        out = value[..., index.clamp_min(0).reshape(-1), :]
        if self._padded:
            out = out * (index >= 0).reshape(-1, 1).to(value.dtype)
        return out.reshape(*value.shape[:-2], self.agents, self.fan_in * value.shape[-1])

    def __repr__(self) -> str:
        return f"Topology(senders={self.senders.tolist()})"


class Nearest(Topology):
    """Receiver ``i`` hears the ``k`` other agents nearest to it (Euclidean, ties to the lower index), nearest
    first, recomputed at every step from the agents' positions ``(..., A, d)``. It has no fixed
    :attr:`senders`, so execution across processes (which wires links once) cannot run it."""

    dynamic = True

    def __init__(self, agents: int, k: Optional[int]) -> None:
        if isinstance(k, bool) or not isinstance(k, int) or not 1 <= k < agents:
            raise ValueError(f"topology knearest needs model.k, an integer in 1..{agents - 1} "
                             f"(agents - 1), got {k!r}")
        self._agents, self._k, self._padded = agents, k, False

    @property
    def senders(self) -> Tensor:
        raise ValueError("topology knearest has no fixed senders (who hears whom changes every step); "
                         "dcomm-eval and dcomm-deploy need a fixed one (all, ring, pairs, graph)")

    def senders_at(self, positions: Optional[Tensor] = None) -> Tensor:
        if positions is None or positions.shape[-2] != self.agents:
            raise ValueError(f"topology knearest needs the agents' positions (..., {self.agents}, d); got "
                             f"{None if positions is None else tuple(positions.shape)}")
        dist = torch.cdist(positions.float(), positions.float())
        dist = dist + torch.diag(torch.full((self.agents,), torch.inf, device=dist.device))  # never itself
        # stable sort: equal distances keep index order, so the neighbour set is a function of the positions
        return dist.sort(dim=-1, stable=True).indices[..., :self.fan_in]

    def heard(self, positions: Optional[Tensor] = None) -> Tensor:
        """``(A, k)`` all true: every slot holds one of the ``k`` nearest, whoever they are."""
        return torch.ones(self.agents, self.fan_in, dtype=torch.bool)

    def route(self, value: Tensor, positions: Optional[Tensor] = None) -> Tensor:
        if value.shape[-2] != self.agents:
            raise ValueError(f"expected {self.agents} agents along dim -2, got shape {tuple(value.shape)}")
        index = self.senders_at(positions).to(value.device)  # (..., A, k)
        lead = torch.broadcast_shapes(value.shape[:-2], index.shape[:-2])
        value = value.expand(*lead, *value.shape[-2:])
        index = index.expand(*lead, *index.shape[-2:]).reshape(*lead, -1, 1)
        out = value.gather(-2, index.expand(*lead, index.shape[-2], value.shape[-1]))
        return out.reshape(*lead, self.agents, self.fan_in * value.shape[-1])

    def __repr__(self) -> str:
        return f"Nearest(agents={self.agents}, k={self.fan_in})"


__all__ = ["Nearest", "TOPOLOGIES", "Topology"]
