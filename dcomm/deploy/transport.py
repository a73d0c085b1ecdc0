"""``dcomm-deploy``: every agent in its own OS process, messages as framed bytes over ZeroMQ on loopback.

Sockets (all bound to ``127.0.0.1``, ports picked by the OS):

* the world (this process: the env) binds a ROUTER; each agent connects a DEALER to it, says
  hello with its inbox's address and pid, gets the directory of inboxes, then per step gets its own
  observation and the active slots and answers with its actions;
* each agent binds a PULL inbox and connects a PUSH to the inbox of every agent that hears it.
  Per step and link it sends one multipart message: a 6-byte part ``sender u16 | step u32`` and
  then one part per env slot, the frame of :mod:`dcomm.frames` (empty when the slot is done or the
  frame was erased). ZeroMQ keeps every part's boundaries, which is the time slot a frame owns.

Byte counts: ``socket_bytes`` is every byte the agents hand to their PUSH sockets (frames and the
6-byte link headers); ``zmtp_header_bytes`` is what ZeroMQ's wire protocol (ZMTP 3) adds on top,
a 2-byte header per part up to 255 bytes (9 bytes above), counted from the parts sent. TCP/IP
headers below that are not counted.
"""

from __future__ import annotations

import json
import multiprocessing as mp
import os
import struct
from typing import Any

import numpy as np
import torch
import zmq

from dcomm.deploy.agent import AgentEnd, LinkStats
from dcomm.deploy.eval import summarize
from dcomm.deploy.world import DeployError, Run, load_run, play
from dcomm.faults import FaultConfig

LINK_HEADER = struct.Struct(">HI")  # sender, step
HOST = "tcp://127.0.0.1"
TIMEOUT_MS = 120_000  # an agent that says nothing this long has failed


def zmtp_header(size: int) -> int:
    """ZMTP 3 frame header bytes of a part of ``size`` bytes (flags and a 1- or 8-byte length)."""
    return 2 if size <= 255 else 9


def _recv(sock: zmq.Socket, what: str, procs: list[Any] = ()) -> list[bytes]:
    """The next multipart message; ``RuntimeError`` after :data:`TIMEOUT_MS`, or at once when one
    of ``procs`` has exited."""
    for _ in range(0, TIMEOUT_MS, 500):
        if sock.poll(500):
            return sock.recv_multipart()
        dead = [p for p in procs if p.exitcode not in (None, 0)]
        if dead:
            raise RuntimeError(f"{dead[0].name} exited with code {dead[0].exitcode} while waiting for {what}")
    raise RuntimeError(f"no {what} within {TIMEOUT_MS // 1000} s")


def agent_main(run_dir: str, index: int, world: str, seed: int, episodes: int, faults: dict[str, Any],
               greedy: bool) -> None:
    """One agent's process: load the run, connect, then speak and act until the world says stop."""
    torch.set_num_threads(1)
    run = load_run(run_dir)
    agent = AgentEnd(run.policy, index, seed=seed, envs=episodes, faults=FaultConfig(**faults), greedy=greedy)
    ctx = zmq.Context()
    ctrl, inbox = ctx.socket(zmq.DEALER), ctx.socket(zmq.PULL)
    outs: dict[int, zmq.Socket] = {}
    sent = {"socket_bytes": 0, "zmtp_header_bytes": 0, "parts": 0}
    try:
        ctrl.connect(world)
        port = inbox.bind_to_random_port(HOST)
        ctrl.send_multipart([b"hello", str(index).encode(), f"{HOST}:{port}".encode(), str(os.getpid()).encode()])
        directory = json.loads(_recv(ctrl, "directory")[1])
        for r in agent.receivers:
            outs[r] = ctx.socket(zmq.PUSH)
            outs[r].connect(directory[r])
        heard = [s for s in agent.hears if s >= 0]
        while True:
            msg = _recv(ctrl, "command")
            if msg[0] == b"stop":
                stats = {**agent.stats.__dict__, **sent}
                ctrl.send_multipart([b"stats", json.dumps(stats).encode()])
                return
            step = int(msg[1])
            active = torch.from_numpy(np.frombuffer(msg[2], dtype=np.bool_).copy())
            obs = torch.from_numpy(np.frombuffer(msg[3], dtype=np.float32).reshape(json.loads(msg[4])).copy())
            for r, frames in agent.speak(step, obs, active).items():
                parts = [LINK_HEADER.pack(index, step), *frames]
                outs[r].send_multipart(parts)
                sent["parts"] += len(parts)
                sent["socket_bytes"] += sum(map(len, parts))
                sent["zmtp_header_bytes"] += sum(zmtp_header(len(p)) for p in parts)
            got: dict[int, list[bytes]] = {}
            while len(got) < len(heard):
                parts = _recv(inbox, f"frames of step {step}")
                sender, at = LINK_HEADER.unpack(parts[0])
                if at != step:
                    raise RuntimeError(f"agent {index}: frames of step {at} from agent {sender} at step {step}")
                got[sender] = parts[1:]
            actions = agent.act(step, got, active)
            ctrl.send_multipart([b"act", actions.to(torch.int64).numpy().tobytes()])
    finally:
        for sock in (ctrl, inbox, *outs.values()):
            sock.close(linger=1000)
        ctx.term()


def deploy(run: Run, *, episodes: int, seed: int, faults: FaultConfig | None = None,
           greedy: bool = False) -> dict[str, Any]:
    """``episodes`` episodes of ``run`` from env seed ``seed``, one process per agent."""
    faults = faults or FaultConfig()
    ctx = zmq.Context()
    router = ctx.socket(zmq.ROUTER)
    spawn = mp.get_context("spawn")
    procs: list[Any] = []
    try:
        world = f"{HOST}:{router.bind_to_random_port(HOST)}"
        fault_args = {k: getattr(faults, k) for k in FaultConfig.__dataclass_fields__}
        procs = [spawn.Process(target=agent_main, name=f"dcomm-agent-{i}", daemon=True,
                               args=(str(run.path), i, world, seed, episodes, fault_args, greedy))
                 for i in range(run.agents)]
        for p in procs:
            p.start()
        ident: dict[int, bytes] = {}
        inboxes, pids = [""] * run.agents, [0] * run.agents
        while len(ident) < run.agents:
            who, _, index, endpoint, pid = _recv(router, "hello from every agent", procs)
            ident[int(index)] = who
            inboxes[int(index)], pids[int(index)] = endpoint.decode(), int(pid)
        for i in range(run.agents):
            router.send_multipart([ident[i], b"directory", json.dumps(inboxes).encode()])

        def step(t: int, obs: list[torch.Tensor], active: torch.Tensor) -> torch.Tensor:
            mask = active.numpy().tobytes()
            for i in range(run.agents):
                o = obs[i].contiguous()
                router.send_multipart([ident[i], b"obs", str(t).encode(), mask, o.numpy().tobytes(),
                                       json.dumps(list(o.shape)).encode()])
            actions: dict[int, torch.Tensor] = {}
            who_is = {v: k for k, v in ident.items()}
            while len(actions) < run.agents:
                who, _, data = _recv(router, f"actions of step {t}", procs)
                actions[who_is[who]] = torch.from_numpy(np.frombuffer(data, dtype=np.int64).copy())
            return torch.stack([actions[i] for i in range(run.agents)], -1)

        result = play(run.env(episodes, seed), step, run.agents)
        for i in range(run.agents):
            router.send_multipart([ident[i], b"stop"])
        stats: dict[int, dict[str, int]] = {}
        who_is = {v: k for k, v in ident.items()}
        while len(stats) < run.agents:
            who, _, data = _recv(router, "stats", procs)
            stats[who_is[who]] = json.loads(data)
        for p in procs:
            p.join(timeout=30)
    finally:
        for p in procs:
            if p.is_alive():
                p.terminate()
                p.join(timeout=10)
        router.close(linger=0)
        ctx.term()
    links = [LinkStats(**{k: s[k] for k in LinkStats.__dataclass_fields__}) for s in stats.values()]
    out = summarize(run, seed, faults, greedy, result, links, pids)
    out["transport"] = f"ZeroMQ {zmq.zmq_version()} (pyzmq {zmq.__version__}), PUSH/PULL over tcp on 127.0.0.1"
    for key in ("socket_bytes", "zmtp_header_bytes", "parts"):
        out[key] = sum(s[key] for s in stats.values())
    out["link_header_bytes"] = LINK_HEADER.size
    return out


__all__ = ["DeployError", "deploy", "load_run", "zmtp_header"]
