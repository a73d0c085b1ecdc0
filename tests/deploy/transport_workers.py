"""Tiny workers for ``test_transport.py`` (no trained run: they start in a fraction of a second), and
``python transport_workers.py PIDS_FILE``: a world of two of them that writes its and their pids to
``PIDS_FILE`` and then waits on them for ever (worker 0 for frames that worker 1 never sends, worker 1
asleep), for a test to kill."""

from __future__ import annotations

import json
import os
import sys
import time

from dcomm.deploy.transport import Worker, World


def echo_main(world: str, index: int) -> None:
    """Answer the world's commands: ``echo`` (the same parts back), ``sleep S``, ``hear I`` (wait for
    frames of step 0 from worker I), ``exit C`` (exit with code C without answering), ``stop``."""
    worker = Worker(world, index, ())
    try:
        while True:
            msg = worker.command()
            if msg[0] == b"stop":
                worker.reply(b"stats", json.dumps(worker.counts).encode())
                return
            if msg[0] == b"sleep":
                time.sleep(float(msg[1]))
            elif msg[0] == b"hear":
                worker.receive([int(msg[1])], 0)
            elif msg[0] == b"exit":
                os._exit(int(msg[1]))
            worker.reply(b"done", *msg)
    finally:
        worker.close()


def deaf_main(world: str, index: int) -> None:
    """A worker that says hello, then ignores SIGTERM and never answers (the world must SIGKILL it)."""
    import signal

    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    Worker(world, index, ())
    while True:
        time.sleep(1)


def world_main(pids_file: str) -> None:
    world = World(echo_main, 2, lambda i: (), "dcomm-test")
    with world:
        tmp = pids_file + ".tmp"
        with open(tmp, "w") as f:
            json.dump({"world": os.getpid(), "workers": world.pids}, f)
        os.replace(tmp, pids_file)
        world.ask({0: [b"hear", b"1"], 1: [b"sleep", b"600"]}, "replies")


if __name__ == "__main__":
    world_main(sys.argv[1])
