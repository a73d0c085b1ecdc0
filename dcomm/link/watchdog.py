"""Whether the other ranks of a run are alive: a watchdog thread per rank, and the error of a lost one.

A rank killed outright (``kill -9``, the out-of-memory killer) says nothing; its peers learn of it when
gloo's connection to it closes, or at gloo's timeout, and a peer that is waiting on a third rank may not
learn of it at all. :class:`Watchdog` looks every :data:`PERIOD_S` at the process of every other rank
(by pid, shared through the rendezvous store: :attr:`dcomm.link.gloo.GlooWire.pids`) and calls its
``on_lost`` with the first rank it finds gone; :func:`wait_lost` is the same look from a rank whose gloo
call just failed. :class:`LostRank` is the error that ends the run in one line.

Liveness is the process's, read from ``/proc`` where there is one (a process that has exited but whose
parent has not reaped it yet, a zombie, is gone), else ``kill(pid, 0)``.
"""

from __future__ import annotations

import os
import threading
import time
from typing import Callable, Mapping, Optional

PERIOD_S = 0.5  # how often the watchdog looks
GRACE_S = 5.0  # how long a rank whose gloo call failed looks for the rank that was lost


class LostRank(RuntimeError):
    """A rank of a partition-parallel run is gone (its message is the run's one-line error)."""

    def __init__(self, rank: int, pid: int, reporter: int) -> None:
        who = "" if reporter == 0 else f" (seen by rank {reporter})"
        super().__init__(f"partition-parallel training: rank {rank} (pid {pid}) lost{who}; the run ends "
                         f"(resume=true continues from its last checkpoint)")
        self.rank, self.pid = rank, pid


def alive(pid: int) -> bool:
    """Whether process ``pid`` runs (a zombie does not)."""
    try:
        with open(f"/proc/{pid}/stat", "rb") as f:
            state = f.read().rsplit(b")", 1)[1].split()[0]  # the field after the command, which may hold spaces
        return state not in (b"Z", b"X")
    except FileNotFoundError:
        return False
    except OSError:  # no /proc here
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return False
        except PermissionError:
            return True
        return True


def first_lost(pids: Mapping[int, int], rank: int) -> Optional[int]:
    """The lowest rank but ``rank`` whose process is gone, a worker before rank 0 (rank 0 gone after a
    worker ended because that worker was lost: the worker is what to report), or None."""
    return next((r for r, pid in sorted(pids.items(), key=lambda kv: (kv[0] == 0, kv[0]))
                 if r != rank and not alive(pid)), None)


def wait_lost(pids: Mapping[int, int], rank: int, wait_s: float = GRACE_S) -> Optional[int]:
    """:func:`first_lost`, looked for up to ``wait_s`` (a peer's gloo error may come before its process is gone)."""
    end = time.monotonic() + wait_s
    while True:
        lost = first_lost(pids, rank)
        if lost is not None or time.monotonic() >= end:
            return lost
        time.sleep(0.05)


class Watchdog:
    """A daemon thread that calls ``on_lost(rank)`` once, from the thread, when another rank is gone.

    Args:
        pids: every rank's pid.
        rank: this rank (not watched).
        on_lost: what to do (it may end the process: ``os._exit``).
    """

    def __init__(self, pids: Mapping[int, int], rank: int, on_lost: Callable[[int], None],
                 period_s: float = PERIOD_S) -> None:
        self.pids, self.rank, self.on_lost, self.period_s = dict(pids), rank, on_lost, period_s
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=f"dcomm-watchdog-{rank}", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.wait(self.period_s):
            lost = first_lost(self.pids, self.rank)
            if lost is not None and not self._stop.is_set():
                self.on_lost(lost)
                return

    def stop(self) -> None:
        """Look no more (a run that ends, whose ranks exit one by one)."""
        self._stop.set()


__all__ = ["GRACE_S", "LostRank", "PERIOD_S", "Watchdog", "alive", "first_lost", "wait_lost"]
