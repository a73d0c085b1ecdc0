"""A team of communicating agents over a TorchRL env, at execution: :class:`TeamRun` and :func:`play`.

Any task whose agents talk through a :class:`~dcomm.rl.comm.Communication` component executes this
way: its execution module rebuilds the trained policy (a :class:`~dcomm.deploy.agent.Speaker`) and
says how to build the env, and :class:`TeamRun` does the rest: it runs ``N`` episodes side
by side (:func:`dcomm.deploy.episodes.play`) and asks a ``step`` function for the agents'
actions, given each agent's own observation; whether the agents live in this process
(:mod:`dcomm.deploy.eval`) or in others (:mod:`dcomm.deploy.processes`) is the ``step`` function's
business. An env with a ``reference_return()`` method (the grid's shortest paths) is scored against it.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Callable, Mapping, Optional

from dcomm.deploy.base import DeployError, Options, Score, Trained
from dcomm.link.faults import FaultConfig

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
        return {**row, "erased": out["erased"], "received": out["received"]}

    def summary(self, out: Mapping[str, Any]) -> str:
        reference = f", return/reference {out['return_over_oracle']:.3f}" if "return_over_oracle" in out else ""
        return (f"{len(out['episodes'])} episodes, mean return {out['mean_return']:.3f}{reference}, "
                f"{out['frame_bits_per_message']:.1f} frame bits/message, {len(out['processes'])} process(es)")


__all__ = ["EnvFactory", "RETURN", "TeamRun"]
