"""One agent at execution: its copy of the policy, its own observation, the shared seed, and bytes.

:class:`AgentEnd` splits a communicating policy's step into its two ends. :meth:`~AgentEnd.speak`
computes the agent's message from its own observation, sends it through the channel with the
dither of its link, and returns one frame (:mod:`dcomm.link.frames`) per env slot for each receiver,
after that link's faults. :meth:`~AgentEnd.act` rebuilds what it received from those bytes and
the seed alone (the dither of each sender's link is drawn again, never sent), and samples the
action. Everything random an agent draws comes from streams keyed by the run's seed: the dither
of link ``s`` from ``SharedNoise(link_seed(seed, DITHER, s))`` (both ends), the faults of link
``s -> r`` from ``link_seed(seed, FAULTS, s, r)``, and the agent's own sampling (actions, sampled
bits, Gumbel noise) from a torch generator state of ``link_seed(seed, AGENT, i)``. So the same
seed gives the same episodes whether the agents share a process (``dcomm-eval``) or not
(``dcomm-deploy``).

The policy is any module with ``speak(obs, index) -> (h, a)``, ``act(h, received, index) -> logits``
(agent ``index``'s own tensors) and a :class:`~dcomm.rl.comm.Communication` at ``.comm``
(:class:`~dcomm.tasks.gridnav.agents.CommPolicy`, :class:`~dcomm.tasks.vmas.agents.MlpCommPolicy`).
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass
from typing import Iterator, Protocol

import torch
from torch import Tensor
from torch.distributions import Categorical

from dcomm.channels.noise import SharedNoise
from dcomm.link.faults import FaultConfig, LinkFaults, link_seed
from dcomm.link.frames import body_bytes, pack_many, unpack
from dcomm.rl.comm import Communication

DITHER, FAULTS, AGENT = 1, 2, 3  # stream kinds of link_seed


class Speaker(Protocol):
    comm: Communication

    def speak(self, obs: Tensor, index: int) -> tuple[Tensor, Tensor]: ...

    def act(self, h: Tensor, received: Tensor, index: int) -> Tensor: ...


@dataclass
class LinkStats:
    """What one agent sent and received."""

    messages: int = 0  # messages sent (one per active env slot and step, counted once per sender)
    frame_bits: int = 0  # bits of their message codes (frame bodies: no slot byte, no check)
    frames: int = 0  # frames put on links (a message goes to each of its receivers)
    frame_bytes: int = 0  # bytes of those frames (slot and check included)
    received: int = 0  # frames expected from senders in active env slots
    erased: int = 0  # ... of which missing or failed


class AgentEnd:
    """Agent ``index`` of ``policy.comm.topology`` at execution over ``envs`` env slots.

    Args:
        policy: the trained policy (only its ``speak``/``act`` and ``comm`` are used).
        index: which agent this is.
        seed: the shared seed of the evaluation.
        envs: env slots ``N`` (episodes run side by side).
        faults: the faults of this agent's outgoing links; its ``hold`` is what this agent does with
            an erased message: read the sender's last intact one in that env slot (zeros before any).
        greedy: take the most likely action instead of sampling it.
    """

    def __init__(self, policy: Speaker, index: int, *, seed: int, envs: int, faults: FaultConfig | None = None,
                 greedy: bool = False) -> None:
        comm = policy.comm
        self.policy, self.index, self.envs, self.greedy = policy, index, envs, greedy
        self.channel, self.codec, self.n = comm.channel, comm.codec, comm.n
        senders = comm.topology.senders
        self.hears = senders[index].tolist()
        self.receivers = [r for r in range(comm.topology.agents) if index in senders[r].tolist()]
        self.noise = {s: SharedNoise(link_seed(seed, DITHER, s)) for s in {index, *self.hears} if s >= 0}
        faults = faults or FaultConfig()
        self.faults = {r: LinkFaults(faults, link_seed(seed, FAULTS, index, r)) for r in self.receivers}
        self.hold = faults.hold
        self.held: dict[int, Tensor] = {}  # with hold: each sender's last values as read, (N, n)
        self.rng = torch.Generator().manual_seed(link_seed(seed, AGENT, index)).get_state()
        self.stats = LinkStats()
        self.h: Tensor | None = None

    @contextlib.contextmanager
    def _own_rng(self) -> Iterator[None]:
        with torch.random.fork_rng(devices=[]), torch.no_grad():
            torch.set_rng_state(self.rng)
            yield
            self.rng = torch.get_rng_state()

    def _noise(self, sender: int, step: int) -> Tensor | None:
        return self.channel.link_noise((self.envs, self.n), self.noise[sender], step)

    def speak(self, step: int, obs: Tensor, active: Tensor) -> dict[int, list[bytes]]:
        """Frames ``{receiver: [frame per env slot]}`` of step ``step`` for the agent's observation
        ``obs`` ``(N, ...)``; slots not ``active`` ``(N,)`` carry nothing (``b""``)."""
        with self._own_rng():
            self.h, a = self.policy.speak(obs, self.index)
            u = self.codec.encode(a)[0]
            eps = self._noise(self.index, step)
            sent = (self.channel(u) if eps is None else self.channel(u, eps=eps)).sent
        if not self.receivers:  # nobody hears this agent: it computes its step's features and sends nothing
            return {}
        packed = iter(pack_many(self.channel, step, sent[active]))  # frames of the active slots only
        frames = [next(packed) if a else b"" for a in active.tolist()]
        sizes = [len(f) for f in frames if f]
        self.stats.messages += len(sizes)
        self.stats.frame_bits += 8 * sum(body_bytes(f) for f in frames if f)
        self.stats.frames += len(sizes) * len(self.receivers)
        self.stats.frame_bytes += sum(sizes) * len(self.receivers)
        return {r: self.faults[r](frames) for r in self.receivers}

    def read(self, sender: int, frames: list[bytes], step: int, active: Tensor) -> Tensor:
        """What the agent's input from ``sender`` is at ``step``: ``(N, n)``, zeros where erased (with
        ``hold``, what it read from ``sender`` at the step before)."""
        out = torch.zeros(self.envs, self.n)
        rows, messages, noise = [], [], []
        draws: dict[int, Tensor | None] = {}
        for e, frame in enumerate(frames):
            if not bool(active[e]):
                continue
            self.stats.received += 1
            got = unpack(self.channel, frame, self.n, step)
            if got is None:
                self.stats.erased += 1
                continue
            sent_step, message = got
            if sent_step not in draws:
                draws[sent_step] = self._noise(sender, sent_step)
            rows.append(e)
            messages.append(message)
            noise.append(None if draws[sent_step] is None else draws[sent_step][e])
        if rows:
            eps = None if noise[0] is None else torch.stack(noise)
            value = self.channel.receive(torch.stack(messages), eps)
            out[rows] = self.codec.decode(value)
        if self.hold:
            fresh = torch.zeros(self.envs, 1, dtype=torch.bool)
            fresh[rows] = True
            if sender in self.held:
                out = torch.where(fresh, out, self.held[sender])
            self.held[sender] = out
        return out

    def act(self, step: int, inbox: dict[int, list[bytes]], active: Tensor) -> Tensor:
        """Actions ``(N,)`` at ``step`` from the frames each heard sender's link delivered."""
        parts = [torch.zeros(self.envs, self.n) if s < 0 else self.read(s, inbox[s], step, active)
                 for s in self.hears]
        with self._own_rng():
            logits = self.policy.act(self.h, torch.cat(parts, -1), self.index)
            dist = Categorical(logits=logits)
            return dist.mode if self.greedy else dist.sample()


__all__ = ["AGENT", "DITHER", "FAULTS", "AgentEnd", "LinkStats", "Speaker"]
