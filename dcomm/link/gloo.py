"""A gloo process group on 127.0.0.1 between the ranks of one run, and the bytes that enter it.

:class:`GlooWire` is one rank's end: point-to-point :meth:`~GlooWire.send` / :meth:`~GlooWire.recv` of byte
tensors (every payload is ``uint8``, so what is counted is what gloo carries, headers of gloo's own aside),
:meth:`~GlooWire.allreduce_` of float tensors, :meth:`~GlooWire.broadcast_object` (rank 0's commands), :meth:`~GlooWire.identical` (a replica check), an optional throttle
(:mod:`dcomm.link.throttle`), the seconds spent in gloo (:attr:`~GlooWire.seconds`) and
the byte counters :attr:`~GlooWire.sent` / :attr:`~GlooWire.received` per ``(peer, kind)``.

The rendezvous is a :class:`torch.distributed.FileStore` in a folder the launcher creates (a
``TCPStore`` would listen on every interface), and gloo's device is bound to ``127.0.0.1``: nothing
of a run listens beyond the loopback. The group is built directly (``ProcessGroupGloo``), not as
torch's default group, so two runs in one process (tests) do not meet.
"""

from __future__ import annotations

import contextlib
import datetime
import os
import pickle
import time
import zlib
from collections import Counter
from typing import Any, Iterable, Iterator, Optional

import torch
from torch import Tensor

from dcomm.link.throttle import TokenBucket, mbit_to_bytes

HOST = "127.0.0.1"
TIMEOUT_S = 120.0  # a peer that does not answer within this ends the collective with an error


def gloo_failure(exc: BaseException) -> bool:
    """Whether ``exc`` is gloo's (a peer's connection closed, a timeout), not the caller's own error."""
    import torch.distributed as dist

    return isinstance(exc, dist.DistError) or "gloo" in str(exc).lower()


class GlooWire:
    """Rank ``rank`` of ``world`` over gloo, met through the file store at ``store_path``.

    Attributes:
        sent, received: bytes of the payloads handed to / taken from gloo, per ``(peer, kind)``
            (``kind``: the caller's label, e.g. ``"forward"`` or ``"backward"``); collectives are not
            counted (the gradients' all-reduce is the same in any data-parallel run).
        pids: every rank's process id, met through the store (:mod:`dcomm.link.watchdog` watches them).
        seconds: wall seconds per phase: ``"comm"`` in gloo's calls and waits (and the throttle),
            ``"throttle"`` held back by it, and what callers time with :meth:`timed` (e.g. ``"codec"``).
        throttle: the outgoing link's :class:`~dcomm.link.throttle.TokenBucket` (``link_mbit``), or None.
    """

    def __init__(self, store_path: str, rank: int, world: int, timeout_s: float = TIMEOUT_S,
                 link_mbit: Optional[float] = None) -> None:
        import torch.distributed as dist
        from torch._C._distributed_c10d import ProcessGroupGloo

        if not 0 <= rank < world:
            raise ValueError(f"rank {rank} outside a world of {world}")
        self.rank, self.world = rank, world
        timeout = datetime.timedelta(seconds=timeout_s)
        opts = ProcessGroupGloo._Options()
        opts._timeout = timeout
        opts._devices = [ProcessGroupGloo.create_device(hostname=HOST)]
        self._store = dist.FileStore(store_path, world)
        self._store.set_timeout(timeout)
        self.group = ProcessGroupGloo(self._store, rank, world, opts)
        self._store.set(f"pid/{rank}", str(os.getpid()))
        self.pids = {r: int(self._store.get(f"pid/{r}")) for r in range(world)}
        self.sent: Counter[tuple[int, str]] = Counter()
        self.received: Counter[tuple[int, str]] = Counter()
        self.seconds: Counter[str] = Counter()
        self.throttle = TokenBucket(mbit_to_bytes(link_mbit)) if link_mbit else None

    @contextlib.contextmanager
    def timed(self, phase: str) -> Iterator[None]:
        """Add the block's wall seconds to :attr:`seconds` ``[phase]``."""
        start = time.perf_counter()
        try:
            yield
        finally:
            self.seconds[phase] += time.perf_counter() - start

    # -- point to point -----------------------------------------------------------------------
    def send(self, data: Tensor, peer: int, tag: int, kind: str) -> Any:
        """Start sending the ``uint8`` tensor ``data`` to ``peer``; returns the work to wait on."""
        assert data.dtype == torch.uint8 and data.is_contiguous()
        self.sent[(peer, kind)] += data.numel()
        with self.timed("comm"):
            if self.throttle is not None:
                self.seconds["throttle"] += self.throttle.take(data.numel())
            return self.group.send([data], peer, tag)

    def recv(self, data: Tensor, peer: int, tag: int, kind: str) -> Any:
        """Start receiving into the ``uint8`` tensor ``data`` (its size is the message's) from ``peer``."""
        assert data.dtype == torch.uint8 and data.is_contiguous()
        self.received[(peer, kind)] += data.numel()
        with self.timed("comm"):
            return self.group.recv([data], peer, tag)

    def wait(self, works: Iterable[Any]) -> None:
        """Wait for the sends and receives ``works`` (timed as ``"comm"``)."""
        with self.timed("comm"):
            for work in works:
                work.wait()

    # -- collectives ----------------------------------------------------------------------------
    def allreduce_(self, tensor: Tensor) -> Tensor:
        """Sum ``tensor`` over the ranks, in place (a world of one leaves it as it is)."""
        if self.world > 1:
            with self.timed("comm"):
                self.group.allreduce([tensor]).wait()
        return tensor

    def broadcast_(self, tensor: Tensor) -> Tensor:
        """Rank 0's ``tensor`` on every rank, in place."""
        if self.world > 1:
            with self.timed("comm"):
                self.group.broadcast(tensor, 0).wait()
        return tensor

    def broadcast_object(self, obj: Optional[Any] = None) -> Any:
        """Rank 0's ``obj`` on every rank (pickled; the others pass nothing)."""
        if self.world == 1:
            return obj
        size = torch.zeros(1, dtype=torch.int64)
        data = b""
        if self.rank == 0:
            data = pickle.dumps(obj)
            size[0] = len(data)
        self.broadcast_(size)
        buf = (torch.frombuffer(bytearray(data), dtype=torch.uint8) if self.rank == 0
               else torch.empty(int(size[0]), dtype=torch.uint8))
        self.broadcast_(buf)
        return obj if self.rank == 0 else pickle.loads(buf.numpy().tobytes())

    def identical(self, tensors: Iterable[Tensor]) -> bool:
        """Whether every rank holds the same ``tensors`` (a CRC32 of their bytes, compared over the ranks)."""
        crc = 0
        for t in tensors:
            crc = zlib.crc32(t.detach().contiguous().cpu().numpy().tobytes(), crc)
        digests = torch.zeros(self.world, dtype=torch.float64)
        digests[self.rank] = crc  # exact: a CRC32 fits a float64's mantissa
        self.allreduce_(digests)
        return bool((digests == digests[0]).all())

    def bytes(self) -> dict[str, int]:
        """The counters as ``{"<kind>_<this rank>_to_<peer>": n, "<kind>_<peer>_to_<this rank>": n}``."""
        out = {f"{kind}_{self.rank}_to_{peer}": n for (peer, kind), n in sorted(self.sent.items())}
        out.update({f"{kind}_{peer}_to_{self.rank}": n for (peer, kind), n in sorted(self.received.items())})
        return out

    def close(self) -> None:
        """Leave the group (the other ranks may still be closing theirs)."""
        try:
            self.group.shutdown()
        except (RuntimeError, AttributeError):  # already gone, or an older torch without shutdown
            pass


__all__ = ["GlooWire", "HOST", "TIMEOUT_S", "gloo_failure"]
