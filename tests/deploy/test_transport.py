"""The deploy transport fails cleanly (``dcomm/deploy/transport.py``): a killed worker is a one-line
:class:`LostWorker` within a few seconds and the world stops every other worker; a killed world's
workers (and multiprocessing's resource tracker) exit within seconds, printing nothing. Tiny workers
(``transport_workers.py``), no trained run."""

from __future__ import annotations

import json
import multiprocessing
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import psutil
import pytest
from transport_workers import deaf_main, echo_main

from dcomm.deploy.transport import (
    GRACE_S,
    WORLD_LOST_EXIT,
    LostWorker,
    TransportError,
    World,
)

HERE = Path(__file__).resolve().parent


def _gone(pid: int) -> bool:
    """No such process, or only its exit status left (a zombie is not running; its reaper is init)."""
    try:
        return psutil.Process(pid).status() == psutil.STATUS_ZOMBIE
    except psutil.NoSuchProcess:
        return True


def _wait_gone(pids, timeout: float) -> list[int]:
    """The pids still running after up to ``timeout`` seconds."""
    deadline = time.monotonic() + timeout
    while True:
        left = [p for p in pids if not _gone(p)]
        if not left or time.monotonic() > deadline:
            return left
        time.sleep(0.05)


def _subreaper(on: bool) -> bool:
    """Linux: make this process the reaper of its orphaned descendants (``PR_SET_CHILD_SUBREAPER``), so
    that a test can reap the workers of a world it killed instead of leaving zombies to init."""
    if not sys.platform.startswith("linux"):
        return False
    import ctypes

    return ctypes.CDLL(None, use_errno=True).prctl(36, int(on), 0, 0, 0) == 0


def _reap(pids) -> None:
    for p in pids:
        try:
            os.waitpid(p, os.WNOHANG)
        except ChildProcessError:  # not ours (no subreaper), or reaped already
            pass


def _kill(procs: list[psutil.Process]) -> None:
    """SIGKILL those still running (psutil checks that a pid was not reused since)."""
    for p in procs:
        try:
            p.kill()
        except psutil.NoSuchProcess:
            pass


def test_workers_answer_and_stop():
    with World(echo_main, 2, lambda i: (), "dcomm-test") as world:
        assert world.ask({0: [b"echo", b"a"], 1: [b"echo", b"b"]}, "echoes") == {
            0: [b"done", b"echo", b"a"], 1: [b"done", b"echo", b"b"]}
        stats = world.stop()
        assert set(stats) == {0, 1} and all(p.exitcode == 0 for p in world.procs)
    assert multiprocessing.active_children() == []


@pytest.mark.parametrize("how", ["while asked", "between asks"])
def test_a_killed_worker_is_a_one_line_error_and_the_world_stops_the_others(how):
    world = World(echo_main, 3, lambda i: (), "dcomm-test")
    pids = list(world.pids)
    procs = [psutil.Process(p) for p in pids]
    try:
        start = time.monotonic()
        if how == "while asked":  # worker 0 waits for worker 1's frames, 1 computes, 2 waits for the world
            threading.Timer(0.3, os.kill, (pids[1], signal.SIGKILL)).start()
            commands = {0: [b"hear", b"1"], 1: [b"sleep", b"60"]}
        else:
            os.kill(pids[1], signal.SIGKILL)
            commands = {i: [b"echo"] for i in range(3)}
        with pytest.raises(LostWorker) as err:
            world.ask(commands, "actions of step 0")
        assert time.monotonic() - start < 3
        message = str(err.value)
        assert message == f"dcomm-test-1 (pid {pids[1]}) was lost (killed by signal 9) while waiting for actions of step 0"
        assert isinstance(err.value, TransportError) and isinstance(err.value, ValueError)  # a one-line error
        assert "\n" not in message
        assert (err.value.name, err.value.pid, err.value.exitcode) == ("dcomm-test-1", pids[1], -9)
        assert world.closed and multiprocessing.active_children() == []  # every other worker stopped and reaped
        assert _wait_gone(pids, 0) == []
        world.close()  # again: nothing to do
    finally:
        world.close()
        _kill(procs)


def test_a_worker_that_fails_or_exits_without_answering_is_named():
    with World(echo_main, 2, lambda i: (), "dcomm-test") as world, \
            pytest.raises(LostWorker, match=r"^dcomm-test-0 \(pid \d+\) exited with code 4 while waiting for step 3$"):
        world.ask({0: [b"exit", b"4"], 1: [b"echo"]}, "step 3")
    with World(echo_main, 2, lambda i: (), "dcomm-test") as world:
        start = time.monotonic()
        with pytest.raises(LostWorker, match=r"^dcomm-test-1 \(pid \d+\) exited with code 0 before answering while"):
            world.ask({0: [b"echo"], 1: [b"exit", b"0"]}, "step 3")
        assert time.monotonic() - start < GRACE_S + 2
    assert multiprocessing.active_children() == []


def test_close_kills_a_worker_that_ignores_sigterm():
    world = World(deaf_main, 1, lambda i: (), "dcomm-deaf")
    pid = world.pids[0]
    procs = [psutil.Process(pid)]
    try:
        start = time.monotonic()
        world.close()
        assert GRACE_S - 0.1 < time.monotonic() - start < GRACE_S + 2
        assert world.procs[0].exitcode == -signal.SIGKILL and _gone(pid)
    finally:
        _kill(procs)


def test_a_killed_world_leaves_no_process_and_no_traceback(tmp_path):
    """The world (a subprocess here, as ``dcomm-deploy`` is) SIGKILLed while it waits on its workers:
    worker 0 waits for frames, worker 1 sleeps. Both, and the resource tracker, are gone within 10 s,
    and their stderr (shared with the world's) stays empty."""
    pids_file, err_file = tmp_path / "pids.json", tmp_path / "stderr.txt"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(HERE), os.environ.get("PYTHONPATH", "")])}
    with open(err_file, "wb") as err:
        world = subprocess.Popen([sys.executable, "-c", "import sys, transport_workers as t; t.world_main(sys.argv[1])",
                                  str(pids_file)], stdout=subprocess.DEVNULL, stderr=err, env=env)
    started: list[int] = []
    procs: list[psutil.Process] = []
    reaper = _subreaper(True)  # the orphaned workers come to this process, which reaps them
    try:
        deadline = time.monotonic() + 60
        while not pids_file.exists():
            assert world.poll() is None, err_file.read_text()
            assert time.monotonic() < deadline, "the world did not start its workers"
            time.sleep(0.05)
        pids = json.loads(pids_file.read_text())
        assert pids["world"] == world.pid
        procs = psutil.Process(world.pid).children(recursive=True)
        started = [c.pid for c in procs]
        assert set(pids["workers"]) < set(started)  # and the resource tracker
        trackers = [p for p in started if p not in pids["workers"]]
        assert len(trackers) == 1 and "resource_tracker" in " ".join(psutil.Process(trackers[0]).cmdline())
        time.sleep(0.5)  # worker 0 waiting for frames, worker 1 asleep
        world.send_signal(signal.SIGKILL)
        world.wait(timeout=10)
        start = time.monotonic()
        assert _wait_gone(started, 10) == []
        assert time.monotonic() - start < 5  # within a few seconds
        assert err_file.read_text() == ""  # no traceback, nothing at all
        if reaper:
            workers = [psutil.Process(p) for p in pids["workers"] if psutil.pid_exists(p)]
            assert all(w.ppid() == os.getpid() for w in workers)
            codes = {p: os.waitpid(p, 0)[1] for p in pids["workers"] if p in {w.pid for w in workers}}
            assert all(os.waitstatus_to_exitcode(c) == WORLD_LOST_EXIT for c in codes.values()), codes
            _reap(started)  # the resource tracker
            assert not [p for p in started if psutil.pid_exists(p)]  # not even a zombie
    finally:
        if world.poll() is None:
            world.kill()
            world.wait()
        _kill(procs)
        _reap(started)
        if reaper:
            _subreaper(False)


def test_a_worker_ignores_ctrl_c_and_the_world_stops_it():
    """Ctrl-C reaches the whole process group: the worker goes on, the world's close stops it."""
    with World(echo_main, 1, lambda i: (), "dcomm-test") as world:
        os.kill(world.pids[0], signal.SIGINT)
        time.sleep(0.2)
        assert world.ask({0: [b"echo"]}, "echo") == {0: [b"done", b"echo"]}
    assert world.procs[0].exitcode == -signal.SIGTERM and _gone(world.pids[0])
