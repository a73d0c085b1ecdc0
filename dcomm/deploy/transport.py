"""``dcomm-deploy``'s transport: one OS process per agent (or graph partition), bytes over ZeroMQ on loopback.

Sockets (all bound to ``127.0.0.1``, ports picked by the OS):

* the world (the ``dcomm-deploy`` process: the env, or the graph's owner) binds a ROUTER; each
  worker connects a DEALER to it, says hello with its inbox's address and pid, gets the directory
  of inboxes, then answers the world's commands (:class:`World`, :class:`Worker`);
* each worker binds a PULL inbox and connects a PUSH to the inbox of every worker it sends to.
  Per step and link it sends one multipart message: a 6-byte part ``sender u16 | step u32``, then
  one part per message, the frame of :mod:`dcomm.link.frames` (empty when the frame was erased; the grid
  sends none for a finished env slot). ZeroMQ keeps every part's boundaries: the time slot a frame owns.

Byte counts (:meth:`Worker.send`): ``socket_bytes`` is every byte handed to the PUSH sockets (frames
and link headers); ``zmtp_header_bytes`` is what ZeroMQ's wire protocol (ZMTP 3) adds on top, a
2-byte header per part up to 255 bytes (9 above), counted from the parts sent. TCP/IP headers
below that are not counted.

Failures end cleanly. The world watches every worker's process (its sentinel, beside the ROUTER in
one poll): a worker that ends while the world waits raises :class:`LostWorker` at once, a one-line
error naming the process (``dcomm-agent-1 (pid 123) was lost (killed by signal 9) while waiting for
actions of step 0``), after the world has stopped every other worker (SIGTERM, then SIGKILL after
:data:`GRACE_S`). A worker checks every :data:`WATCH_S` that the world is still its parent; when it
is not (the world was killed) it exits at once with :data:`WORLD_LOST_EXIT`, printing nothing, and
multiprocessing's resource tracker (started by the spawn, it holds nothing of ours) exits with the
last of them. Workers ignore SIGINT: Ctrl-C reaches the whole process group, and the world stops them.
"""

from __future__ import annotations

import json
import multiprocessing as mp
import os
import signal
import struct
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any, Self

import zmq

LINK_HEADER = struct.Struct(">HI")  # sender, step
HOST = "tcp://127.0.0.1"
TIMEOUT_MS = 120_000  # a peer that says nothing this long has failed
GRACE_S = 2.0  # a worker that has not exited this long after SIGTERM is killed; a clean exit's reply may lag this long
WATCH_S = 0.25  # how often a worker checks that its world is alive
WORLD_LOST_EXIT = 3  # a worker's exit code when its world is gone
TRANSPORT = f"ZeroMQ {zmq.zmq_version()} (pyzmq {zmq.__version__}), PUSH/PULL over tcp on 127.0.0.1"


def zmtp_header(size: int) -> int:
    """ZMTP 3 frame header bytes of a part of ``size`` bytes (flags and a 1- or 8-byte length)."""
    return 2 if size <= 255 else 9


class TransportError(RuntimeError, ValueError):
    """A deployment that cannot go on (a worker lost, or silent past :data:`TIMEOUT_MS`); the message
    is one line. Also a ``ValueError``, so that the commands' one-line error handling, which catches
    ``ValueError``, reports it as one line with a non-zero exit code."""


class LostWorker(TransportError):
    """A worker process ended while the world waited on it: killed, failed, or exited before it answered.
    ``name``, ``pid`` and ``exitcode`` (negative: the signal) say which and how."""

    def __init__(self, message: str, *, name: str | None = None, pid: int | None = None,
                 exitcode: int | None = None) -> None:
        super().__init__(message)
        self.name, self.pid, self.exitcode = name, pid, exitcode


def _lost(proc: Any, what: str) -> LostWorker:
    code = proc.exitcode
    if code is None:
        how = "was lost"
    elif code < 0:
        how = f"was lost (killed by signal {-code})"
    elif code > 0:
        how = f"exited with code {code}"
    else:
        how = "exited with code 0 before answering"
    return LostWorker(f"{proc.name} (pid {proc.pid}) {how} while waiting for {what}", name=proc.name,
                      pid=proc.pid, exitcode=code)


def _recv(sock: zmq.Socket, what: str) -> list[bytes]:
    """The next multipart message; ``RuntimeError`` after :data:`TIMEOUT_MS`."""
    if sock.poll(TIMEOUT_MS):
        return sock.recv_multipart()
    raise RuntimeError(f"no {what} within {TIMEOUT_MS // 1000} s")


def _watch_world(world_pid: int) -> None:
    """A worker's watchdog thread: exit the process, quietly, once the world is no longer its parent."""
    while os.getppid() == world_pid:
        time.sleep(WATCH_S)
    os._exit(WORLD_LOST_EXIT)  # no traceback, no cleanup: the sockets go with the process


def _worker_main(target: Callable[..., None], world_pid: int, address: str, index: int, *args: Any) -> None:
    """A worker process's entry: ignore SIGINT (the world stops its workers), watch the world, run ``target``."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    threading.Thread(target=_watch_world, args=(world_pid,), name="dcomm-watch-world", daemon=True).start()
    target(address, index, *args)


class Worker:
    """A worker process's sockets: a DEALER to the world, a PULL inbox, a PUSH to each receiver
    (``receivers`` at once, any other on its first :meth:`send`)."""

    def __init__(self, world: str, index: int, receivers: Sequence[int]) -> None:
        self.index = index
        self.ctx = zmq.Context()
        self.ctrl, self.inbox = self.ctx.socket(zmq.DEALER), self.ctx.socket(zmq.PULL)
        self.outs: dict[int, zmq.Socket] = {}
        self.counts = {"socket_bytes": 0, "zmtp_header_bytes": 0, "parts": 0}
        self.ctrl.connect(world)
        port = self.inbox.bind_to_random_port(HOST)
        self.ctrl.send_multipart([b"hello", str(index).encode(), f"{HOST}:{port}".encode(),
                                  str(os.getpid()).encode()])
        self.directory = json.loads(_recv(self.ctrl, "directory")[1])
        for r in receivers:
            self._out(r)

    def _out(self, receiver: int) -> zmq.Socket:
        if receiver not in self.outs:
            self.outs[receiver] = self.ctx.socket(zmq.PUSH)
            self.outs[receiver].connect(self.directory[receiver])
        return self.outs[receiver]

    def command(self) -> list[bytes]:
        """The world's next command."""
        return _recv(self.ctrl, "command")

    def reply(self, *parts: bytes) -> None:
        self.ctrl.send_multipart(list(parts))

    def send(self, receiver: int, step: int, frames: Sequence[bytes]) -> None:
        """One step's frames to ``receiver``, behind the link header."""
        parts = [LINK_HEADER.pack(self.index, step), *frames]
        self._out(receiver).send_multipart(parts)
        self.counts["parts"] += len(parts)
        self.counts["socket_bytes"] += sum(map(len, parts))
        self.counts["zmtp_header_bytes"] += sum(zmtp_header(len(p)) for p in parts)

    def receive(self, senders: Sequence[int], step: int) -> dict[int, list[bytes]]:
        """The frames of ``step`` from each of ``senders``."""
        got: dict[int, list[bytes]] = {}
        while len(got) < len(senders):
            parts = _recv(self.inbox, f"frames of step {step}")
            sender, at = LINK_HEADER.unpack(parts[0])
            if at != step or sender not in senders:
                raise RuntimeError(f"worker {self.index}: frames of step {at} from {sender} at step {step}")
            got[sender] = parts[1:]
        return got

    def close(self) -> None:
        for sock in (self.ctrl, self.inbox, *self.outs.values()):
            sock.close(linger=1000)
        self.ctx.term()


class World:
    """The world's end: spawns ``count`` workers running ``target(world_address, index, *args(index))``,
    waits for their hellos and sends them the directory; :meth:`ask` and :meth:`stop` talk to them;
    :meth:`close` stops every process it started (also on leaving a ``with`` block). A worker that
    ends while the world waits raises :class:`LostWorker` once every other worker is stopped."""

    def __init__(self, target: Callable[..., None], count: int, args: Callable[[int], tuple], name: str) -> None:
        self.ctx = zmq.Context()
        self.router = self.ctx.socket(zmq.ROUTER)
        self.procs: list[Any] = []
        self.ended: dict[int, float] = {}  # worker -> when the world saw its process end
        self.closed = False
        try:
            address = f"{HOST}:{self.router.bind_to_random_port(HOST)}"
            spawn = mp.get_context("spawn")
            self.procs = [spawn.Process(target=_worker_main, name=f"{name}-{i}", daemon=True,
                                        args=(target, os.getpid(), address, i, *args(i))) for i in range(count)]
            for p in self.procs:
                p.start()
            self.ident: dict[int, bytes] = {}
            inboxes, self.pids = [""] * count, [0] * count
            while len(self.ident) < count:
                who, _, index, endpoint, pid = self._recv("hello from every worker", set(range(count)) - set(self.ident))
                self.ident[int(index)] = who
                inboxes[int(index)], self.pids[int(index)] = endpoint.decode(), int(pid)
            self.index = {v: k for k, v in self.ident.items()}
            for i in range(count):
                self.router.send_multipart([self.ident[i], b"directory", json.dumps(inboxes).encode()])
        except BaseException:
            self.close()
            raise

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _recv(self, what: str, waiting: set[int]) -> list[bytes]:
        """The router's next message. A worker whose process fails meanwhile (or one of ``waiting``
        that exits cleanly and has no reply in within :data:`GRACE_S`) raises :class:`LostWorker`,
        silence past :data:`TIMEOUT_MS` :class:`TransportError`; either after :meth:`close`."""
        try:
            return self._poll(what, waiting)
        except TransportError:
            self.close()
            raise

    def _poll(self, what: str, waiting: set[int]) -> list[bytes]:
        poller = zmq.Poller()
        poller.register(self.router, zmq.POLLIN)
        sentinels = {}
        for i, p in enumerate(self.procs):
            if i not in self.ended:
                poller.register(p.sentinel, zmq.POLLIN)  # readable once the process has ended
                sentinels[p.sentinel] = i
        deadline = time.monotonic() + TIMEOUT_MS / 1000
        while True:
            for i in self.ended:
                if self.procs[i].exitcode != 0:
                    raise _lost(self.procs[i], what)
            late = [i for i in waiting if i in self.ended and time.monotonic() > self.ended[i] + GRACE_S]
            if late:
                raise _lost(self.procs[late[0]], what)
            left = deadline - time.monotonic()
            if left <= 0:
                raise TransportError(f"no {what} within {TIMEOUT_MS // 1000} s")
            events = dict(poller.poll(int(1000 * min(left, GRACE_S)) + 1))
            if self.router in events:
                return self.router.recv_multipart()
            for fd in set(events) & set(sentinels):
                poller.unregister(fd)
                i = sentinels.pop(fd)
                self.procs[i].join(GRACE_S)  # reap it: its exit code
                self.ended[i] = time.monotonic()

    def ask(self, commands: dict[int, list[bytes]], what: str) -> dict[int, list[bytes]]:
        """Send each worker its command, and gather one reply from each."""
        for i, parts in commands.items():
            self.router.send_multipart([self.ident[i], *parts])
        out: dict[int, list[bytes]] = {}
        while len(out) < len(commands):
            who, *parts = self._recv(what, set(commands) - set(out))
            if who in self.index:
                out[self.index[who]] = parts
        return out

    def stop(self) -> dict[int, dict[str, Any]]:
        """Every worker's final stats (JSON), then wait for them to exit."""
        replies = self.ask({i: [b"stop"] for i in self.ident}, "stats")
        for p in self.procs:
            p.join(timeout=30)
        return {i: json.loads(parts[-1]) for i, parts in replies.items()}

    def close(self) -> None:
        """Stop every worker still running (SIGTERM, SIGKILL after :data:`GRACE_S`), reap them all,
        close the router. Idempotent."""
        if self.closed:
            return
        self.closed = True
        started = [p for p in self.procs if p.pid is not None]
        for p in started:
            if p.is_alive():
                p.terminate()
        deadline = time.monotonic() + GRACE_S
        for p in started:
            p.join(max(0.0, deadline - time.monotonic()))
            if p.exitcode is None:
                p.kill()
                p.join(GRACE_S)
        self.router.close(linger=0)
        self.ctx.term()


__all__ = ["GRACE_S", "LINK_HEADER", "TRANSPORT", "WORLD_LOST_EXIT", "LostWorker", "TransportError", "Worker", "World",
           "zmtp_header"]
