"""A team of communicating agents over a TorchRL env, at execution: :class:`TeamRun` and :func:`play`.

Any task whose agents talk through a :class:`~dcomm.rl.comm.Communication` component executes this
way: its execution module rebuilds the trained policy (a :class:`~dcomm.deploy.agent.Speaker`) and
says how to build the env, and :class:`TeamRun` does the rest. :func:`play` runs ``N`` episodes side
by side (one per env slot, from the env's seed) and asks a ``step`` function for the agents'
actions, given each agent's own observation; whether the agents live in this process
(:mod:`dcomm.deploy.eval`) or in others (:mod:`dcomm.deploy.processes`) is the ``step`` function's
business. An env with a ``reference_return()`` method (the grid's shortest paths) is scored against it.
"""

from __future__ import annotations

import hashlib
import time
from pathlib import Path
from typing import Any, Callable, Mapping, Optional

import torch
from torch import Tensor

from dcomm.deploy.base import DeployError, Options, Score, Trained
from dcomm.link.faults import FaultConfig
from dcomm.rl.keys import GROUP

Step = Callable[[int, list[Tensor], Tensor], Tensor]  # (step, obs per agent, active) -> actions (N, A)
EnvFactory = Callable[[int, int], Any]  # (episodes, seed) -> a TorchRL env with that many slots
RETURN = Score("mean_return", "mean team return", "the same evaluation episodes at every rate; team return per episode")


class TeamRun(Trained):
    """A finished run of agents that talk over an env.

    Args:
        path: the run directory; objs: its config objects.
        policy: the trained policy, parameters loaded, in eval mode.
        make_env: ``(episodes, seed) -> env`` with ``episodes`` slots.
        score: what ``dcomm-robustness`` reports (default: the mean team return).
        apart: None, or why the agents cannot run as separate processes (``dcomm-deploy`` refuses it).
    """

    options = frozenset({"--episodes", "--greedy", "--flip", "--flip-01", "--flip-10", "--erase", "--delay", "--hold"})

    def __init__(self, path: Path, objs: dict[str, Any], policy: Any, make_env: EnvFactory, *,
                 score: Score = RETURN, apart: Optional[str] = None) -> None:
        self.path, self.objs, self.policy, self.make_env = Path(path), objs, policy, make_env
        self.channel = policy.comm.channel
        self.agents = policy.comm.topology.agents
        self.score, self.apart = score, apart

    def env(self, episodes: int, seed: int):
        """The run's env with ``episodes`` slots, seeded with ``seed``."""
        return self.make_env(episodes, seed)

    def evaluate(self, opts: Options) -> dict[str, Any]:
        from dcomm.deploy.eval import evaluate

        return evaluate(self, episodes=opts.episodes, seed=opts.seed, faults=opts.faults, greedy=opts.greedy)

    def deploy(self, opts: Options) -> dict[str, Any]:
        if self.apart is not None:
            raise DeployError(self.apart)
        from dcomm.deploy.processes import deploy

        return deploy(self, episodes=opts.episodes, seed=opts.seed, faults=opts.faults, greedy=opts.greedy)

    def robustness(self, faults: FaultConfig, *, episodes: int, seed: int) -> dict[str, Any]:
        from dcomm.deploy.eval import evaluate

        out = evaluate(self, episodes=episodes, seed=seed, faults=faults)
        row = {"mean_return": out["mean_return"], "frame_bits_per_message": out["frame_bits_per_message"]}
        row[self.score.key] = out[self.score.key]
        row["erased_fraction"] = out["erased"] / max(out["received"], 1)
        return row

    def summary(self, out: Mapping[str, Any]) -> str:
        reference = f", return/reference {out['return_over_oracle']:.3f}" if "return_over_oracle" in out else ""
        return (f"{len(out['episodes'])} episodes, mean return {out['mean_return']:.3f}{reference}, "
                f"{out['frame_bits_per_message']:.1f} frame bits/message, {len(out['processes'])} process(es)")


def play(env, step: Step, agents: int) -> dict[str, Any]:
    """One episode in each of ``env``'s slots until all are done; ``step`` gives the actions.

    Returns ``episodes`` (``return``, ``length`` per slot), ``actions_sha256`` (a digest of every
    action taken in an active slot, in order), ``step_ms`` (the time of each ``step`` call) and, for an
    env with ``reference_return()``, ``oracle_return`` (its mean over the same starts).
    """
    td = env.reset()
    n = env.batch_size[0]
    reference = getattr(env, "reference_return", None)
    best = reference().double() if callable(reference) else None
    ret, length = torch.zeros(n, dtype=torch.float64), torch.zeros(n, dtype=torch.long)
    active = torch.ones(n, dtype=torch.bool)
    digest, step_ms = hashlib.sha256(), []
    for t in range(env.max_steps):
        obs = td[GROUP, "observation"]
        start = time.perf_counter()
        actions = step(t, [obs[:, i] for i in range(agents)], active.clone())
        step_ms.append(1000 * (time.perf_counter() - start))
        digest.update(actions[active].to(torch.int8).numpy().tobytes())
        td.set((GROUP, "action"), actions)
        nxt = env.step(td)["next"]
        ret += torch.where(active, nxt[GROUP, "reward"][:, 0, 0].double(), 0.0)
        length += active.long()
        active &= ~nxt["done"][:, 0]
        if not active.any():
            break
        td = nxt
    episodes = [{"return": float(r), "length": int(s)} for r, s in zip(ret.tolist(), length.tolist())]
    out = {"episodes": episodes, "actions_sha256": digest.hexdigest(), "step_ms": step_ms}
    if best is not None:
        out["oracle_return"] = float(best.mean())
    return out


__all__ = ["EnvFactory", "RETURN", "Step", "TeamRun", "play"]
