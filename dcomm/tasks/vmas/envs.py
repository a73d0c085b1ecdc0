"""The task's TorchRL envs from their configs, with the env's own communication off unless asked for.

* :func:`vmas_env`: dcomm's two scenarios (:mod:`dcomm.tasks.vmas.scenarios`), or any VMAS scenario by
  name with its keyword arguments. VMAS's own communication (``dim_c``) is switched off by making every
  agent silent before VMAS lays out the actions: no agent has a communication action, and what an
  agent would hear of another (``state.c``) stays zeros.
* :func:`pettingzoo_env`: a PettingZoo parallel env through TorchRL's ``PettingZooWrapper``,
  ``num_envs`` side by side in a ``SerialEnv``. In the MPE family (``mpe2``) every agent is made
  silent: its ``say`` part of the action is ignored and what others hear of it is zeros.
* :func:`factory_env`: a user's env by import path (``env.factory``).

A VMAS env of one homogeneous group is used as it is; every other env is seen through
:class:`~dcomm.tasks.vmas.team.OneGroup` (one group ``"agents"``, padded observations, root ``done``).
Bad names, keyword arguments and factories are one :class:`EnvError` line.
"""

from __future__ import annotations

import functools
import importlib
import inspect
import warnings
from typing import Any, Callable, Optional

from dcomm.data import DataError

UNUSED = "passed but not used by the scenario"  # VMAS's warning for keyword arguments a scenario ignores


class EnvError(DataError):
    """An env that cannot be built from its config (one line: the key, then why)."""


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0] if text else ''}"


def silence_vmas(scenario: Any) -> Any:
    """``scenario`` whose world's agents are all silent (VMAS builds no communication action for them,
    and their ``state.c`` stays zeros); returns the same object."""
    make_world = scenario.make_world

    @functools.wraps(make_world)
    def silent_world(batch_dim: int, device: Any, **kwargs: Any) -> Any:
        world = make_world(batch_dim, device, **kwargs)
        for agent in world.agents:
            agent._silent = True  # VMAS has no setter; Environment reads .silent after make_world
        return world

    scenario.make_world = silent_world
    return scenario


def speaks(world: Any) -> bool:
    """Whether any agent of a VMAS or MPE ``world`` has the env's own communication."""
    return bool(getattr(world, "dim_c", 0)) and any(not agent.silent for agent in world.agents)


def vmas_env(cfg: Any, seed: int, num_envs: Optional[int] = None, positions: bool = False) -> Any:
    """The TorchRL env of ``cfg.scenario`` (discrete actions, CPU), seeded with ``seed``; with ``positions``,
    every agent's position at ``("agents", "position")`` too (:class:`~dcomm.tasks.vmas.team.AgentPositions`)."""
    env = _vmas_env(cfg, seed, num_envs)
    if not positions:
        return env
    from torchrl.envs import TransformedEnv

    from dcomm.tasks.vmas.team import AgentPositions, OneGroup

    if isinstance(env, OneGroup):
        raise EnvError(f"model.topology=knearest: VMAS's {cfg.scenario} has several agent groups; positions are "
                       "read from VMAS envs of one group")
    return TransformedEnv(env, AgentPositions())


def _vmas_env(cfg: Any, seed: int, num_envs: Optional[int] = None) -> Any:
    from torchrl.envs.libs.vmas import VmasEnv  # imports VMAS: only when a VMAS task runs

    num_envs = cfg.num_envs if num_envs is None else num_envs
    if cfg.ours:
        from dcomm.tasks.vmas.scenarios import OURS

        comm = {"comm": cfg.comm} if cfg.comm else {}
        return VmasEnv(OURS[cfg.scenario](), num_envs=num_envs, continuous_actions=False,
                       max_steps=cfg.max_steps, seed=seed, device="cpu", **comm, **cfg.kwargs)
    from vmas.scenarios import load

    scenario = load(f"{cfg.scenario}.py").Scenario()
    if not cfg.comm:
        silence_vmas(scenario)
    where = f"env.kwargs={cfg.kwargs} (VMAS's {cfg.scenario})"
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            env = VmasEnv(scenario, num_envs=num_envs, continuous_actions=False, max_steps=cfg.max_steps,
                          seed=seed, device="cpu", **cfg.kwargs)
        except Exception as exc:  # the scenario's own check of its arguments
            raise EnvError(f"{where}: {_first_line(exc)}") from exc
    unused = [str(w.message) for w in caught if UNUSED in str(w.message)]
    if unused:
        raise EnvError(f"{where}: {unused[0].split(UNUSED)[0]}{UNUSED}")
    if cfg.comm and not speaks(env._env.world):
        raise EnvError(f"env.comm=true: VMAS's {cfg.scenario} has no communication of its own (dim_c = 0 or "
                       "every agent silent)")
    if list(env.group_map) == ["agents"]:  # one homogeneous group, as dcomm's agents read it
        return env
    from dcomm.tasks.vmas.team import OneGroup

    return OneGroup(env, cfg.max_steps)


def _parallel_env(cfg: Any) -> Callable[..., Any]:
    try:
        module = importlib.import_module(cfg.module)
    except ModuleNotFoundError as exc:
        hint = " (mpe2 envs: simple_reference_v3, simple_speaker_listener_v4, simple_world_comm_v3, ...)" \
            if cfg.module.startswith("mpe2.") else " (is its folder on PYTHONPATH?)"
        raise EnvError(f"env.scenario={cfg.scenario}: no module {cfg.module}{hint}") from exc
    make = getattr(module, "parallel_env", None)
    if not callable(make):
        raise EnvError(f"env.scenario={cfg.scenario}: {cfg.module} has no parallel_env (a PettingZoo parallel env)")
    return make


def _pettingzoo_one(make: Callable[..., Any], kwargs: dict[str, Any], silent: bool) -> Any:
    from torchrl.envs.libs.pettingzoo import PettingZooWrapper

    raw = make(**kwargs)
    world = getattr(raw.unwrapped, "world", None)
    if silent and world is not None:
        for agent in world.agents:
            agent.silent = True  # MPE: the say action is dropped, state.c is zeros at every step
    return PettingZooWrapper(raw, categorical_actions=True)


def _mpe_moves(env: Any, world: Any) -> Optional[dict[str, int]]:
    """Per group of a silenced MPE env, the actions that are left: its moves (``2 dim_p + 1`` for a
    movable agent, MPE's discrete layout, else 1); None for continuous actions."""
    if getattr(env._env.unwrapped, "continuous_actions", False):
        return None
    moves = {agent.name: 2 * world.dim_p + 1 if agent.movable else 1 for agent in world.agents}
    return {group: max(moves[name] for name in names) for group, names in env.group_map.items()}


def pettingzoo_env(cfg: Any, seed: int, num_envs: Optional[int] = None) -> Any:
    """``num_envs`` copies of ``cfg``'s PettingZoo parallel env side by side, in one group, seeded from
    ``seed`` (copy ``i`` with ``seed + i``). An env with a ``max_cycles`` argument gets ``max_steps``."""
    from torchrl.envs import SerialEnv

    from dcomm.tasks.vmas.team import OneGroup

    make = _parallel_env(cfg)
    kwargs = dict(cfg.kwargs)
    try:
        if "max_cycles" in inspect.signature(make).parameters and "max_cycles" not in kwargs:
            kwargs["max_cycles"] = cfg.max_steps
    except ValueError:
        pass
    where = f"env.kwargs={cfg.kwargs} ({cfg.scenario})"
    try:
        probe = make(**kwargs)
    except Exception as exc:
        raise EnvError(f"{where}: {_first_line(exc)}") from exc
    world = getattr(probe.unwrapped, "world", None)
    if cfg.comm and (world is None or not speaks(world)):
        raise EnvError(f"env.comm=true: {cfg.scenario} has no communication of its own that dcomm knows "
                       "(an MPE world whose agents speak)")
    probe.close()
    one = functools.partial(_pettingzoo_one, make, kwargs, not cfg.comm)
    counts = None if cfg.comm or world is None else _mpe_moves(one(), world)
    env = OneGroup(SerialEnv(num_envs or cfg.num_envs, one), cfg.max_steps, counts)
    env.set_seed(seed)
    return env


def resolve_factory(path: str) -> Callable[..., Any]:
    """The callable of ``env.factory=path``; it must take ``num_envs=`` and ``seed=`` (one line if not)."""
    from dcomm.graphs.loader import resolve_callable

    return resolve_callable(path, f"env.factory={path}", error=EnvError, num_envs=1, seed=0)


def factory_env(cfg: Any, seed: int, num_envs: Optional[int] = None) -> Any:
    """The env ``cfg.factory(num_envs=, seed=, **cfg.kwargs)`` returns, checked, in one group."""
    from torchrl.envs import EnvBase

    from dcomm.tasks.vmas.team import OneGroup

    where = f"env.factory={cfg.factory}"
    num_envs = cfg.num_envs if num_envs is None else num_envs
    make = resolve_factory(cfg.factory)
    try:
        inspect.signature(make).bind(num_envs=num_envs, seed=seed, **cfg.kwargs)
    except TypeError as exc:
        raise EnvError(f"{where}: env.kwargs={cfg.kwargs} do not fit its arguments ({exc})") from exc
    except ValueError:
        pass
    env = make(num_envs=num_envs, seed=seed, **cfg.kwargs)
    if not isinstance(env, EnvBase):
        raise EnvError(f"{where} returned a {type(env).__name__}, expected a torchrl.envs.EnvBase")
    if tuple(env.batch_size) != (num_envs,):
        raise EnvError(f"{where} returned an env of batch_size {tuple(env.batch_size)}, expected ({num_envs},) "
                       f"(num_envs={num_envs})")
    try:
        return OneGroup(env, cfg.max_steps)
    except ValueError as exc:
        raise EnvError(f"{where}: {exc}") from exc


__all__ = ["EnvError", "factory_env", "pettingzoo_env", "resolve_factory", "silence_vmas", "speaks", "vmas_env"]
