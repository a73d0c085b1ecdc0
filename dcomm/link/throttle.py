"""A link slower than loopback: a token bucket that holds each send back to a configured rate.

:class:`TokenBucket` is one rank's outgoing link (``train.link_mbit``, :class:`dcomm.link.gloo.GlooWire`):
``rate`` bytes a second refill it, up to ``burst`` bytes; a send of ``n`` bytes takes ``n`` tokens, and
waits, before it is handed to gloo, until the bucket holds them. With ``burst = 0`` (the default) every
send waits ``n / rate``: the time its bytes take on a link of that rate, one send after the other (one
link per rank, shared by its peers). Only what :meth:`GlooWire.send` carries is held back (the cut links'
messages, their sizes and gradients), not the collectives (the gradients' all-reduce, the same for
every channel).
"""

from __future__ import annotations

import time
from typing import Callable


def mbit_to_bytes(mbit: float) -> float:
    """Bytes a second of a link of ``mbit`` megabits (10^6 bits) a second."""
    return mbit * 1e6 / 8


class TokenBucket:
    """``rate`` bytes/s, ``burst`` bytes of credit (the bucket starts full); ``clock`` and ``sleep`` for tests."""

    def __init__(self, rate: float, burst: float = 0.0, clock: Callable[[], float] = time.monotonic,
                 sleep: Callable[[float], None] = time.sleep) -> None:
        if not rate > 0 or burst < 0:
            raise ValueError(f"a token bucket needs rate > 0 and burst >= 0, got {rate} and {burst}")
        self.rate, self.burst, self._clock, self._sleep = float(rate), float(burst), clock, sleep
        self._tokens, self._last = self.burst, clock()

    def delay(self, n: int) -> float:
        """Seconds a send of ``n`` bytes must wait now; takes its tokens (the caller then waits that long)."""
        now = self._clock()
        tokens = min(self.burst, self._tokens + (now - self._last) * self.rate)
        wait = max(0.0, (n - tokens) / self.rate)
        self._tokens, self._last = tokens + wait * self.rate - n, now + wait
        return wait

    def take(self, n: int) -> float:
        """Wait until ``n`` bytes may go; returns the seconds waited."""
        wait = self.delay(n)
        if wait > 0:
            self._sleep(wait)
        return wait


__all__ = ["TokenBucket", "mbit_to_bytes"]
