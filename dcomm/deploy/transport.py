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
"""

from __future__ import annotations

import json
import multiprocessing as mp
import os
import struct
from typing import Any, Callable, Sequence

import zmq

LINK_HEADER = struct.Struct(">HI")  # sender, step
HOST = "tcp://127.0.0.1"
TIMEOUT_MS = 120_000  # a peer that says nothing this long has failed
TRANSPORT = f"ZeroMQ {zmq.zmq_version()} (pyzmq {zmq.__version__}), PUSH/PULL over tcp on 127.0.0.1"


def zmtp_header(size: int) -> int:
    """ZMTP 3 frame header bytes of a part of ``size`` bytes (flags and a 1- or 8-byte length)."""
    return 2 if size <= 255 else 9


def _recv(sock: zmq.Socket, what: str, procs: Sequence[Any] = ()) -> list[bytes]:
    """The next multipart message; ``RuntimeError`` after :data:`TIMEOUT_MS`, or at once when one
    of ``procs`` has failed."""
    for _ in range(0, TIMEOUT_MS, 500):
        if sock.poll(500):
            return sock.recv_multipart()
        dead = [p for p in procs if p.exitcode not in (None, 0)]
        if dead:
            raise RuntimeError(f"{dead[0].name} exited with code {dead[0].exitcode} while waiting for {what}")
    raise RuntimeError(f"no {what} within {TIMEOUT_MS // 1000} s")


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
    :meth:`close` stops every process it started."""

    def __init__(self, target: Callable[..., None], count: int, args: Callable[[int], tuple], name: str) -> None:
        self.ctx = zmq.Context()
        self.router = self.ctx.socket(zmq.ROUTER)
        self.procs: list[Any] = []
        try:
            address = f"{HOST}:{self.router.bind_to_random_port(HOST)}"
            spawn = mp.get_context("spawn")
            self.procs = [spawn.Process(target=target, name=f"{name}-{i}", daemon=True, args=(address, i, *args(i)))
                          for i in range(count)]
            for p in self.procs:
                p.start()
            self.ident: dict[int, bytes] = {}
            inboxes, self.pids = [""] * count, [0] * count
            while len(self.ident) < count:
                who, _, index, endpoint, pid = _recv(self.router, "hello from every worker", self.procs)
                self.ident[int(index)] = who
                inboxes[int(index)], self.pids[int(index)] = endpoint.decode(), int(pid)
            self.index = {v: k for k, v in self.ident.items()}
            for i in range(count):
                self.router.send_multipart([self.ident[i], b"directory", json.dumps(inboxes).encode()])
        except BaseException:
            self.close()
            raise

    def ask(self, commands: dict[int, list[bytes]], what: str) -> dict[int, list[bytes]]:
        """Send each worker its command, and gather one reply from each."""
        for i, parts in commands.items():
            self.router.send_multipart([self.ident[i], *parts])
        out: dict[int, list[bytes]] = {}
        while len(out) < len(commands):
            who, *parts = _recv(self.router, what, self.procs)
            out[self.index[who]] = parts
        return out

    def stop(self) -> dict[int, dict[str, Any]]:
        """Every worker's final stats (JSON), then wait for them to exit."""
        replies = self.ask({i: [b"stop"] for i in self.ident}, "stats")
        for p in self.procs:
            p.join(timeout=30)
        return {i: json.loads(parts[-1]) for i, parts in replies.items()}

    def close(self) -> None:
        for p in self.procs:
            if p.is_alive():
                p.terminate()
                p.join(timeout=10)
        self.router.close(linger=0)
        self.ctx.term()


__all__ = ["LINK_HEADER", "TRANSPORT", "World", "Worker", "zmtp_header"]
