"""Schemas of the VMAS task's groups: the envs (``conf/env/vmas.yaml``, ``pettingzoo.yaml``,
``factory.yaml``), ``conf/model/mlpcomm.yaml`` and ``conf/task/vmas.yaml`` (training is
``conf/train/a2c.yaml``, shared with the grid). Each env config builds its env (:meth:`make`,
:mod:`dcomm.tasks.vmas.envs`); importing this module imports neither VMAS nor TorchRL."""

from __future__ import annotations

import importlib.util
import re
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path
from typing import Any, Final, Optional

from dcomm.registry import register_config
from dcomm.rl.keys import RECEIVERS, TOPOLOGIES
from dcomm.rl.config import check_message_entropy
from dcomm.validate import integer, number, one_of

#: dcomm's own versions (:mod:`dcomm.tasks.vmas.scenarios`): these names never mean VMAS's
SCENARIO_NAMES: Final[tuple[str, ...]] = ("simple_reference", "simple_speaker_listener", "team_reference")
#: the keyword arguments of dcomm's team_reference (:mod:`dcomm.tasks.vmas.team_reference`): integers >= 2 and a bool
TEAM_KWARGS: Final[tuple[str, ...]] = ("n_agents", "landmarks", "shared_reward")


@cache
def vmas_scenarios() -> tuple[str, ...]:
    """Every scenario VMAS ships (its ``scenarios/``, ``scenarios/mpe/`` and ``scenarios/debug/``
    files, as ``vmas.scenarios.load`` finds them), listed without importing VMAS."""
    spec = importlib.util.find_spec("vmas")
    if spec is None or not spec.submodule_search_locations:
        return ()
    root = Path(next(iter(spec.submodule_search_locations))) / "scenarios"
    return tuple(sorted({p.stem for p in root.rglob("*.py") if not p.stem.startswith("_")}))


def _env_counts(env: Any) -> None:
    for key in ("num_envs", "max_steps"):
        integer(f"env.{key}", getattr(env, key), 1)
    if not isinstance(env.kwargs, dict) or not all(isinstance(k, str) for k in env.kwargs):
        raise ValueError(f"env.kwargs must be a mapping of keyword arguments, got {env.kwargs!r}")


def _no_kwargs(values: Any) -> set[str]:
    return set() if values.get("kwargs") else {"kwargs"}


@register_config("env", "vmas")
@dataclass
class VmasConfig:
    """Schema of ``conf/env/vmas.yaml``: dcomm's two scenarios, or any of VMAS's by name, its own
    keyword arguments in ``kwargs``.

    ``comm``: the env's own communication. For dcomm's scenarios ``0`` (off) or ``C >= 2`` symbols; for
    VMAS's, ``false`` (every agent silenced, so the dcomm channel is the only path) or ``true`` (the
    scenario's own, a reference arm)."""

    name: str
    scenario: str = "simple_reference"
    num_envs: int = 256
    max_steps: int = 100
    comm: Any = 0
    kwargs: dict[str, Any] = field(default_factory=dict, metadata={"open": True})

    @staticmethod
    def irrelevant_keys(values: Any) -> set[str]:
        """Without the env's own communication (``comm = 0``) the key changes nothing, as before it existed;
        nor do empty ``kwargs``."""
        return (set() if values.get("comm") else {"comm"}) | _no_kwargs(values)

    @property
    def ours(self) -> bool:
        """Whether ``scenario`` is one of dcomm's own (:data:`SCENARIO_NAMES`)."""
        return self.scenario in SCENARIO_NAMES

    def __post_init__(self) -> None:
        one_of("env.scenario", self.scenario, SCENARIO_NAMES + tuple(n for n in vmas_scenarios()
                                                                    if n not in SCENARIO_NAMES))
        _env_counts(self)
        if self.scenario == "team_reference":
            for key, value in self.kwargs.items():
                one_of("env.kwargs of team_reference", key, TEAM_KWARGS)
                if key == "shared_reward" and not isinstance(value, bool):
                    raise ValueError(f"env.kwargs.shared_reward must be true or false, got {value!r}")
                if key != "shared_reward":
                    integer(f"env.kwargs.{key}", value, 2)
            if self.comm:
                raise ValueError(f"env.comm: team_reference has no communication of its own; leave it 0, "
                                 f"got {self.comm}")
        elif self.ours:
            if self.kwargs:
                raise ValueError(f"env.kwargs: dcomm's {self.scenario} takes none (env.comm sets its own "
                                 f"communication), got {self.kwargs}")
            if isinstance(self.comm, bool) or not isinstance(self.comm, int) or self.comm < 0 or self.comm == 1:
                raise ValueError(f"env.comm must be 0 (off) or an integer >= 2 (symbols of the env's own "
                                 f"communication), got {self.comm}")
        elif not isinstance(self.comm, bool) and self.comm != 0:
            raise ValueError(f"env.comm must be false (silenced) or true (VMAS's own communication) for VMAS's "
                             f"{self.scenario}; a number of symbols is for dcomm's own scenarios, got {self.comm}")

    def make(self, seed: int, num_envs: Optional[int] = None, positions: bool = False) -> Any:
        """The TorchRL env, seeded with ``seed`` (:func:`dcomm.tasks.vmas.envs.vmas_env`); ``positions``: with the
        agents' positions (for ``model.topology=knearest``)."""
        from dcomm.tasks.vmas.envs import vmas_env

        return vmas_env(self, seed, num_envs, positions)

    def label(self) -> str:
        return self.scenario



@register_config("env", "pettingzoo")
@dataclass
class PettingZooConfig:
    """Schema of ``conf/env/pettingzoo.yaml``: a PettingZoo parallel env through TorchRL's
    ``PettingZooEnv``, ``num_envs`` of them side by side (``SerialEnv``).

    ``scenario``: an env of ``mpe2`` by module name (``simple_reference_v3``) or any module with a
    ``parallel_env`` by its dotted path. ``comm``: the MPE family's own ``say`` actions; ``false``
    silences every agent (its ``say`` is ignored and what it would be heard saying reads zeros)."""

    name: str
    scenario: str = "simple_reference_v3"
    num_envs: int = 8
    max_steps: int = 25
    comm: bool = False
    kwargs: dict[str, Any] = field(default_factory=dict, metadata={"open": True})

    @staticmethod
    def irrelevant_keys(values: Any) -> set[str]:
        return (set() if values.get("comm") else {"comm"}) | _no_kwargs(values)

    def __post_init__(self) -> None:
        if not isinstance(self.scenario, str) or not re.fullmatch(r"[A-Za-z_][\w.]*", self.scenario):
            raise ValueError(f"env.scenario must be an mpe2 env (simple_reference_v3) or a module path "
                             f"(pkg.module with a parallel_env), got {self.scenario!r}")
        _env_counts(self)
        if not isinstance(self.comm, bool):
            raise ValueError(f"env.comm must be true or false, got {self.comm!r}")

    @property
    def module(self) -> str:
        """The module of the env: ``mpe2.<scenario>`` for an undotted name."""
        return self.scenario if "." in self.scenario else f"mpe2.{self.scenario}"

    def make(self, seed: int, num_envs: Optional[int] = None) -> Any:
        from dcomm.tasks.vmas.envs import pettingzoo_env

        return pettingzoo_env(self, seed, num_envs)

    def label(self) -> str:
        return self.scenario


@register_config("env", "factory")
@dataclass
class FactoryConfig:
    """Schema of ``conf/env/factory.yaml``: a user's env by import path, ``factory(num_envs=, seed=,
    **kwargs)`` returning a TorchRL ``EnvBase`` batched ``(num_envs,)`` with one or more agent groups
    (discrete actions). Its own communication, if it has any, is the user's to switch off."""

    name: str
    factory: Optional[str] = None
    num_envs: int = 8
    max_steps: int = 100
    kwargs: dict[str, Any] = field(default_factory=dict, metadata={"open": True})
    comm: bool = False  # never set: dcomm cannot see a user env's own communication

    @staticmethod
    def irrelevant_keys(values: Any) -> set[str]:
        return {"comm"} | _no_kwargs(values)

    def __post_init__(self) -> None:
        if self.factory is not None and (not isinstance(self.factory, str) or ":" not in self.factory):
            raise ValueError(f"env.factory must be 'package.module:function', got {self.factory!r}")
        _env_counts(self)
        if self.comm:
            raise ValueError("env.comm: dcomm cannot switch a user env's own communication on or off; "
                             "leave it false (the factory decides)")

    def make(self, seed: int, num_envs: Optional[int] = None) -> Any:
        from dcomm.tasks.vmas.envs import factory_env

        return factory_env(self, seed, num_envs)

    def label(self) -> str:
        return str(self.factory)


@register_config("model", "mlpcomm")
@dataclass
class MlpCommModelConfig:
    """Schema of ``conf/model/mlpcomm.yaml``."""

    name: str
    message_size: int = 10
    hidden: int = 128
    critic_hidden: int = 128
    share_params: Optional[bool] = None
    topology: Optional[str] = None
    edges: Optional[list[Any]] = None
    sender_gain: float = 1.0
    receiver_gain: float = 4.0
    receiver_offset: float = 0.5
    k: Optional[int] = None
    receiver: str = "slots"

    @staticmethod
    def irrelevant_keys(values: Any) -> set[str]:
        """Per-sender slots (``receiver = slots``) and no ``k`` are the layout before these keys existed."""
        return ({"k"} if values.get("k") is None else set()) | ({"receiver"} if values.get("receiver") == "slots"
                                                                 else set())

    def __post_init__(self) -> None:
        for key in ("message_size", "hidden", "critic_hidden"):
            integer(f"model.{key}", getattr(self, key), 1)
        one_of("model.topology", self.topology, TOPOLOGIES, null=True)
        one_of("model.receiver", self.receiver, RECEIVERS)
        if (self.topology == "graph") != (self.edges is not None):
            raise ValueError("model.edges ([[sender, receiver], ...]) goes with model.topology=graph, and only with it")
        if (self.topology == "knearest") != (self.k is not None):
            raise ValueError("model.k (how many nearest agents each one hears) goes with model.topology=knearest, "
                             "and only with it")
        integer("model.k", self.k, 1, null=True)
        for key in ("sender_gain", "receiver_gain"):
            number(f"model.{key}", getattr(self, key), 0, low_open=True)
        number("model.receiver_offset", self.receiver_offset)


@dataclass
class VmasTaskConfig:
    """Schema of ``conf/task/vmas.yaml``."""

    name: str

    @staticmethod
    def check(objs: Any) -> None:
        loss = objs.get("loss")
        if loss is not None and getattr(loss, "rate", 0.0):
            raise ValueError("loss.rate is not used by task=vmas; set loss.rate=0")
        env, channel = objs.get("env"), objs.get("channel")
        if env is not None and getattr(env, "comm", 0) and channel is not None and channel.name != "none":
            raise ValueError(f"env.comm={env.comm} is the env's own communication, a reference arm: "
                             f"use it with channel=none (got channel={channel.name})")
        if env is not None and hasattr(env, "factory"):
            if env.factory is None:
                raise ValueError("env=factory needs env.factory=package.module:function (a callable that returns "
                                 "a TorchRL env with an agent group)")
            from dcomm.tasks.vmas.envs import resolve_factory

            resolve_factory(env.factory)  # a bad path is one line before anything is written
        model = objs.get("model")
        if env is not None and getattr(model, "topology", None) == "knearest" and not isinstance(env, VmasConfig):
            raise ValueError(f"model.topology=knearest reads the agents' positions, which only VMAS envs expose "
                             f"(env=vmas); env={env.name} has none")
        if objs.get("teacher") is not None:
            raise ValueError("teacher= distils a graph model's predictions; task=vmas has no teacher")
        check_message_entropy(objs)


__all__ = ["FactoryConfig", "MlpCommModelConfig", "PettingZooConfig", "SCENARIO_NAMES", "VmasConfig", "VmasTaskConfig",
           "vmas_scenarios"]
