"""The environment side of an evaluation, and the trained run it evaluates.

:func:`load_run` rebuilds a finished run's config, env and policy from its directory;
:func:`play` runs ``N`` episodes side by side (one per env slot, from the env's seed) and asks a
``step`` function for the agents' actions, given each agent's own observation. Whether the agents
live in this process or in others is the ``step`` function's business (:mod:`dcomm.deploy.eval`,
:mod:`dcomm.deploy.transport`).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import time
from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace
from typing import Any, Callable

import torch
from torch import Tensor

from dcomm.checkpoint import MODEL_FILE, load_checkpoint
from dcomm.channels import build_channel
from dcomm.registry import REGISTRIES, load_plugins
from dcomm.runs import RUN_INFO

Step = Callable[[int, list[Tensor], Tensor], Tensor]  # (step, obs per agent, active) -> actions (N, A)
SUPPORTED = ("gridnav", "vmas", "cora")


class DeployError(ValueError):
    """A run or an option that execution cannot use (one line, exit code 2)."""


def refuse_hold(task: str, hold: bool) -> None:
    """``--hold`` is an RL option: a Cora link carries one message per layer, with nothing before it."""
    if hold and task == "cora":
        raise DeployError("--hold applies to RL runs: a Cora link carries one message per layer, with nothing before it")


@dataclass
class Run:
    """A finished RL run: its config objects, its directory, and its policy (parameters loaded)."""

    path: Path
    objs: dict[str, Any]
    policy: Any
    agents: int

    @property
    def task(self) -> str:
        return self.objs["task"].name

    def env(self, episodes: int, seed: int):
        """The run's env with ``episodes`` slots, seeded with ``seed``."""
        cfg = dataclasses.replace(self.objs["env"], num_envs=episodes)
        if self.task == "vmas":
            from dcomm.tasks.vmas.task import make_env

            return make_env(cfg, seed)
        from dcomm.tasks.gridnav.env import GridNavEnv

        return GridNavEnv.from_config(cfg, seed=seed)


def _objects(config: dict[str, Any]) -> dict[str, Any]:
    load_plugins()
    out: dict[str, Any] = {}
    for group, values in config.items():
        if group == "data" and isinstance(values, dict):  # a plain section, no schema
            out[group] = SimpleNamespace(**values)
        if not isinstance(values, dict) or group not in REGISTRIES or "name" not in values:
            continue
        entry = REGISTRIES[group][values["name"]]
        known = {f.name for f in dataclasses.fields(entry.config)}
        out[group] = entry.config(**{k: v for k, v in values.items() if k in known})
    return out


def run_objects(path: str | Path) -> dict[str, Any]:
    """The config objects of the finished run in ``path``; :class:`DeployError` if it is not one of a
    task execution supports."""
    path = Path(path)
    info_file, model_file = path / RUN_INFO, path / MODEL_FILE
    if not info_file.is_file() or not model_file.is_file():
        raise DeployError(f"{path}: not a finished run (needs {RUN_INFO} and {MODEL_FILE})")
    try:
        objs = _objects(json.loads(info_file.read_text())["config"])
    except (ValueError, KeyError, TypeError) as exc:
        raise DeployError(f"{info_file}: unreadable config ({exc})") from exc
    task = objs["task"].name
    if task not in SUPPORTED:
        raise DeployError(f"{path}: execution supports task {', '.join(SUPPORTED)}; this run is {task!r}")
    return objs


def load_run(path: str | Path):
    """The run in ``path``: a :class:`Run` (grid) or a :class:`~dcomm.deploy.graph.GraphRun` (Cora)."""
    path = Path(path)
    objs = run_objects(path)
    task = objs["task"].name
    model_file = path / MODEL_FILE
    if task == "cora":
        from dcomm.deploy.graph import load_graph_run

        return load_graph_run(path, objs)
    state = load_checkpoint(model_file, task)
    torch.manual_seed(0)  # the modules' initial values are overwritten by the state below
    if task == "vmas":
        from dcomm.rl.onpolicy import make_loss
        from dcomm.tasks.vmas.task import build_agents, make_env

        channel = build_channel(objs["channel"])
        env = make_env(dataclasses.replace(objs["env"], num_envs=1), 0)  # for its specs only
        actor, policy, critic = build_agents(objs, env, channel)
        loss = make_loss(objs["train"], actor, critic)[0]
    else:
        from dcomm.tasks.gridnav.task import build

        env, channel, actor, policy, critic, loss, gae, opt = build(objs, seed=0)
    loss.load_state_dict(state["model"])
    channel.set_state(state["channel"])
    policy.eval()
    return Run(path=path, objs=objs, policy=policy, agents=policy.comm.topology.agents)


def play(env, step: Step, agents: int) -> dict[str, Any]:
    """One episode in each of ``env``'s slots until all are done; ``step`` gives the actions.

    Returns ``episodes`` (``return``, ``length`` per slot), ``actions_sha256`` (a digest of every
    action taken in an active slot, in order), ``step_ms`` (the time of each ``step`` call) and, on
    the grid, ``oracle_return`` (the mean return of shortest paths from the same starts).
    """
    from dcomm.rl.keys import GROUP

    td = env.reset()
    n = env.batch_size[0]
    best = None
    if hasattr(env, "goal"):  # the grid: the return of shortest paths from these starts
        from dcomm.tasks.gridnav.dynamics import oracle_return

        best = oracle_return(env.loc, env.goal, env.weights).double()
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


__all__ = ["DeployError", "Run", "SUPPORTED", "Step", "load_run", "play", "refuse_hold", "run_objects"]
