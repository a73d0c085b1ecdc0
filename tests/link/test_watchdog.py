"""dcomm/link/watchdog.py: a rank's watch on the processes of the others."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time

import pytest

from dcomm.link.watchdog import LostRank, Watchdog, alive, first_lost, wait_lost


@pytest.fixture
def sleeper():
    """``sleeper()``: a child process that sleeps (killed and reaped at the end)."""
    procs = []

    def start() -> subprocess.Popen:
        procs.append(subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"]))
        return procs[-1]

    yield start
    for p in procs:
        if p.poll() is None:
            p.kill()
        p.wait()


def test_a_process_is_alive_until_killed_even_before_it_is_reaped(sleeper):
    p = sleeper()
    assert alive(os.getpid()) and alive(p.pid)
    os.kill(p.pid, signal.SIGKILL)
    end = time.monotonic() + 5
    while alive(p.pid) and time.monotonic() < end:  # a zombie until p.wait(): not alive
        time.sleep(0.01)
    assert not alive(p.pid) and p.returncode is None  # not reaped yet
    p.wait()
    assert not alive(p.pid)


def test_the_lost_rank_is_the_lowest_gone_but_this_one(sleeper):
    a, b = sleeper(), sleeper()
    pids = {0: os.getpid(), 1: a.pid, 2: b.pid}
    assert first_lost(pids, 0) is None
    t = time.monotonic()
    assert wait_lost(pids, 0, 0.2) is None and time.monotonic() - t >= 0.2
    b.kill()
    b.wait()
    assert wait_lost(pids, 0) == 2 and first_lost(pids, 2) is None  # a rank does not watch itself


def test_the_watchdog_calls_back_once_within_a_period(sleeper):
    p = sleeper()
    seen, called = [], threading.Event()
    dog = Watchdog({0: os.getpid(), 1: p.pid}, 0, lambda r: (seen.append((r, time.monotonic())), called.set()),
                   period_s=0.05)
    time.sleep(0.2)
    assert not seen
    t = time.monotonic()
    p.kill()
    assert called.wait(5) and seen[0][0] == 1 and seen[0][1] - t < 1.0
    time.sleep(0.2)
    assert len(seen) == 1
    dog.stop()


def test_a_stopped_watchdog_says_nothing(sleeper):
    p = sleeper()
    seen = []
    dog = Watchdog({0: os.getpid(), 1: p.pid}, 0, seen.append, period_s=0.05)
    dog.stop()
    p.kill()
    time.sleep(0.3)
    assert seen == []


def test_the_lost_rank_is_one_line():
    msg = str(LostRank(2, 1234, 1))
    assert "\n" not in msg and "rank 2 (pid 1234) lost (seen by rank 1)" in msg and "resume=true" in msg
    assert "seen by" not in str(LostRank(1, 5, 0))
