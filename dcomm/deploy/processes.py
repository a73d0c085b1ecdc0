"""A team deployed: each agent in its own process (:class:`~dcomm.deploy.transport.Worker`), the env in the world.

Per step the world sends each agent only its own observation and the active env slots; the agent
speaks (:meth:`AgentEnd.speak`), sends each receiver the frames of the active slots (a finished
slot has no part on the link), reads the frames of the agents it
hears, and answers with its actions (:meth:`AgentEnd.act`). ``step_ms`` is the world's time per
step; ``agent_compute_ms`` the slowest agent's speak and act in it (the rest is the transport and
the waits on it).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import json
import time
from typing import Any

import numpy as np
import torch

from dcomm.deploy.agent import AgentEnd, LinkStats
from dcomm.deploy.eval import summarize
from dcomm.deploy.transport import LINK_HEADER, TRANSPORT, World, Worker
from dcomm.deploy.base import load_run
from dcomm.deploy.episodes import play
from dcomm.link.faults import FaultConfig

if TYPE_CHECKING:
    from dcomm.deploy.team import TeamRun


def _expand(parts: list[bytes], active: list[bool]) -> list[bytes]:
    """One frame per env slot from the parts of the active slots (``b""`` in the finished ones)."""
    if len(parts) != sum(active):
        raise RuntimeError(f"{len(parts)} frames for {sum(active)} active env slots")
    got = iter(parts)
    return [next(got) if a else b"" for a in active]


def agent_main(world: str, index: int, run_dir: str, seed: int, episodes: int, faults: dict[str, Any],
               greedy: bool) -> None:
    """One agent's process: load the run, connect, then speak and act until the world says stop."""
    torch.set_num_threads(1)
    run = load_run(run_dir)
    agent = AgentEnd(run.policy, index, seed=seed, envs=episodes, faults=FaultConfig(**faults), greedy=greedy)
    worker = Worker(world, index, agent.receivers)
    compute_ms: list[float] = []  # speak + act per step, without the waits on sockets
    try:
        heard = [s for s in agent.hears if s >= 0]
        while True:
            msg = worker.command()
            if msg[0] == b"stop":
                stats = {**agent.stats.__dict__, **worker.counts, "compute_ms": compute_ms}
                worker.reply(b"stats", json.dumps(stats).encode())
                return
            step = int(msg[1])
            active = torch.from_numpy(np.frombuffer(msg[2], dtype=np.bool_).copy())
            obs = torch.from_numpy(np.frombuffer(msg[3], dtype=np.float32).reshape(json.loads(msg[4])).copy())
            start = time.perf_counter()
            frames = agent.speak(step, obs, active)
            spoke = time.perf_counter()
            on = active.tolist()
            for r, f in frames.items():  # a finished env slot has no part on the link
                worker.send(r, step, [frame for frame, a in zip(f, on) if a])
            inbox = {s: _expand(parts, on) for s, parts in worker.receive(heard, step).items()}
            heard_at = time.perf_counter()
            actions = agent.act(step, inbox, active)
            compute_ms.append(1000 * (spoke - start + time.perf_counter() - heard_at))
            worker.reply(b"act", actions.to(torch.int64).numpy().tobytes())
    finally:
        worker.close()


def deploy(run: TeamRun, *, episodes: int, seed: int, faults: FaultConfig | None = None,
           greedy: bool = False) -> dict[str, Any]:
    """``episodes`` episodes of ``run`` from env seed ``seed``, one process per agent."""
    faults = faults or FaultConfig()
    fault_args = {k: getattr(faults, k) for k in FaultConfig.__dataclass_fields__}
    world = World(agent_main, run.agents, lambda i: (str(run.path), seed, episodes, fault_args, greedy), "dcomm-agent")
    try:
        def step(t: int, obs: list[torch.Tensor], active: torch.Tensor) -> torch.Tensor:
            mask = active.numpy().tobytes()
            commands = {i: [b"obs", str(t).encode(), mask, obs[i].contiguous().numpy().tobytes(),
                            json.dumps(list(obs[i].shape)).encode()] for i in range(run.agents)}
            replies = world.ask(commands, f"actions of step {t}")
            return torch.stack([torch.from_numpy(np.frombuffer(replies[i][-1], dtype=np.int64).copy())
                                for i in range(run.agents)], -1)

        result = play(run.env(episodes, seed), step, run.agents)
        stats = world.stop()
    finally:
        world.close()
    links = [LinkStats(**{k: s[k] for k in LinkStats.__dataclass_fields__}) for s in stats.values()]
    out = summarize(run, seed, faults, greedy, result, links, world.pids)
    out["transport"] = TRANSPORT
    for key in ("socket_bytes", "zmtp_header_bytes", "parts"):
        out[key] = sum(s[key] for s in stats.values())
    out["link_header_bytes"] = LINK_HEADER.size
    slowest = np.max([s["compute_ms"] for s in stats.values()], axis=0)  # the world waits for the slowest agent
    out["agent_compute_ms"] = {"mean": float(slowest.mean()), "p50": float(np.percentile(slowest, 50)),
                               "p99": float(np.percentile(slowest, 99))}
    return out


__all__ = ["agent_main", "deploy"]
