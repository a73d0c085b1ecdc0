"""``dcomm-eval``: a trained run's agents in one process, their messages as framed bytes in memory.

The reference for :mod:`dcomm.deploy.transport`: the same :class:`~dcomm.deploy.agent.AgentEnd`
objects, the same frames and faults, handed over in memory instead of over sockets.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import os
from typing import Any

import numpy as np
import torch

from dcomm.deploy.agent import AgentEnd, LinkStats
from dcomm.deploy.episodes import play
from dcomm.link.faults import FaultConfig

if TYPE_CHECKING:
    from dcomm.deploy.team import TeamRun


def summarize(run: TeamRun, seed: int, faults: FaultConfig, greedy: bool, result: dict[str, Any],
              stats: list[LinkStats], pids: list[int]) -> dict[str, Any]:
    """The JSON both commands write: episodes, frame bits and link counts, the action digest, pids."""
    episodes = result["episodes"]
    total = {f: sum(getattr(s, f) for s in stats) for f in LinkStats.__dataclass_fields__}
    step_ms = np.asarray(result["step_ms"])
    return {
        "run": str(run.path), "task": run.task, "channel": run.channel.label(), "seed": seed,
        "greedy": greedy, "faults": faults.label(),
        "episodes": episodes,
        "mean_return": float(np.mean([e["return"] for e in episodes])),
        "mean_length": float(np.mean([e["length"] for e in episodes])),
        **({"return_over_oracle": float(np.mean([e["return"] for e in episodes]) / result["oracle_return"])}
           if "oracle_return" in result else {}),
        "frame_bits": total["frame_bits"],
        "frame_bits_per_message": total["frame_bits"] / max(total["messages"], 1),
        "frame_bits_per_episode": total["frame_bits"] / max(len(episodes), 1),
        **{k: total[k] for k in ("messages", "frames", "frame_bytes", "received", "erased")},
        "actions_sha256": result["actions_sha256"],
        "steps": len(step_ms),
        "step_ms": {"mean": float(step_ms.mean()), "p50": float(np.percentile(step_ms, 50)),
                    "p99": float(np.percentile(step_ms, 99))},
        "processes": pids,
    }


def evaluate(run: TeamRun, *, episodes: int, seed: int, faults: FaultConfig | None = None,
             greedy: bool = False) -> dict[str, Any]:
    """``episodes`` episodes of ``run`` from env seed ``seed``, every agent in this process."""
    faults = faults or FaultConfig()
    agents = [AgentEnd(run.policy, i, seed=seed, envs=episodes, faults=faults, greedy=greedy)
              for i in range(run.agents)]

    def step(t: int, obs: list[torch.Tensor], active: torch.Tensor) -> torch.Tensor:
        out = [agent.speak(t, obs[agent.index], active) for agent in agents]
        inbox = [{a.index: sent[r] for a, sent in zip(agents, out) if r in sent} for r in range(run.agents)]
        return torch.stack([agent.act(t, inbox[agent.index], active) for agent in agents], -1)

    result = play(run.env(episodes, seed), step, run.agents)
    return summarize(run, seed, faults, greedy, result, [a.stats for a in agents], [os.getpid()])


__all__ = ["evaluate", "summarize"]
