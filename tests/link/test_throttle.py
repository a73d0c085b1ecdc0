"""dcomm/link/throttle.py: a token bucket that holds sends to a rate; on a gloo wire, the time it holds them."""

from __future__ import annotations

import time

import pytest
import torch

from dcomm.link.throttle import TokenBucket, mbit_to_bytes


class Clock:
    """A clock that only the bucket's sleeps (and the test) move."""

    def __init__(self) -> None:
        self.now = 0.0

    def sleep(self, s: float) -> None:
        self.now += s


def test_each_send_waits_its_bytes_over_the_rate_one_after_the_other():
    clock = Clock()
    bucket = TokenBucket(1000.0, clock=lambda: clock.now, sleep=clock.sleep)
    assert bucket.take(500) == pytest.approx(0.5) and clock.now == pytest.approx(0.5)
    assert bucket.take(250) == pytest.approx(0.25) and clock.now == pytest.approx(0.75)
    clock.now += 10.0  # an idle link stores nothing without a burst
    assert bucket.take(100) == pytest.approx(0.1)


def test_a_burst_goes_at_once_then_the_rate_holds():
    clock = Clock()
    bucket = TokenBucket(1000.0, burst=300.0, clock=lambda: clock.now, sleep=clock.sleep)
    assert bucket.take(200) == 0.0 and bucket.take(100) == 0.0  # the full bucket
    assert bucket.take(100) == pytest.approx(0.1)
    clock.now += 1.0  # refilled up to the burst, not beyond
    assert bucket.take(300) == 0.0 and bucket.take(1) == pytest.approx(0.001)


def test_megabits_and_bad_rates():
    assert mbit_to_bytes(100) == 12.5e6 and mbit_to_bytes(0.008) == 1000
    with pytest.raises(ValueError, match="rate > 0"):
        TokenBucket(0.0)


def test_a_throttled_wire_holds_its_sends_to_bytes_over_rate(gloo_ranks):
    """0.08 Mbit/s = 10 kB/s: rank 0's 1500 bytes in three sends take 0.15 s to go and to arrive."""

    def work(wire):
        wire.allreduce_(torch.zeros(1))  # both start together
        wire.seconds.clear()
        start = time.perf_counter()
        if wire.rank == 0:
            wire.wait([wire.send(torch.zeros(n, dtype=torch.uint8), 1, 3, "forward") for n in (500, 400, 600)])
        else:
            wire.wait([wire.recv(torch.empty(n, dtype=torch.uint8), 0, 3, "forward") for n in (500, 400, 600)])
        return time.perf_counter() - start, dict(wire.seconds)

    out = gloo_ranks(2, work, link_mbit=0.08)
    (sent, seconds), (arrived, _) = out[0], out[1]
    assert seconds["throttle"] == pytest.approx(0.15, abs=1e-9)  # what the bucket asked for: bytes / rate
    assert 0.15 <= seconds["comm"] <= sent < 0.15 + 1.0  # slept at least that, in gloo's time
    assert arrived >= 0.15 - 0.05  # the receiver waits for the held-back bytes too
