"""What execution asks of a trained run, whatever its task: the :class:`Trained` protocol.

A task that can execute apart names its execution module in :attr:`dcomm.tasks.base.Task.execution`;
that module's ``load(path, objs) -> Trained`` rebuilds the run from its directory. ``dcomm-eval``,
``dcomm-deploy`` and ``dcomm-robustness`` then only call the methods below and never ask which task
it is. Agents that talk over an env (grid, VMAS, a plugin's env) share one implementation,
:class:`dcomm.deploy.team.TeamRun`; a graph split into partitions is the Cora task's own.
"""

from __future__ import annotations

import importlib
import json
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar, Mapping

from dcomm.link.faults import FaultConfig


class DeployError(ValueError):
    """A run or an option that execution cannot use (one line, exit code 2)."""


@dataclass(frozen=True)
class Options:
    """What ``dcomm-eval`` / ``dcomm-deploy`` were asked for; ``given`` names the options set on the
    command line (those a run cannot use are refused, see :meth:`Trained.check`)."""

    episodes: int = 100
    seed: int = 0
    greedy: bool = False
    faults: FaultConfig = field(default_factory=FaultConfig)
    partitions: int | None = None
    partitioner: str = "metis"
    given: frozenset[str] = frozenset()


#: every option a run may accept, by its command-line name
OPTIONS = ("--episodes", "--greedy", "--flip", "--flip-01", "--flip-10", "--erase", "--delay", "--hold",
           "--partitions", "--partitioner")


@dataclass(frozen=True)
class Score:
    """What ``dcomm-robustness`` scores a run by: a key of the evaluation's output and its words."""

    key: str
    label: str  # the figure's axis, e.g. "test accuracy"
    what: str  # one sentence: what is evaluated at every rate


class Trained(ABC):
    """A finished run, ready to execute: evaluated in this process, deployed apart, scored under faults.

    Attributes:
        path: the run directory.
        objs: its config objects (group -> dataclass).
        channel: the trained channel (its label names the run's channel).
        options: the command-line options (:data:`OPTIONS`) that apply to it.
        score: what ``dcomm-robustness`` reports.
    """

    options: ClassVar[frozenset[str]] = frozenset()
    path: Path
    objs: dict[str, Any]
    channel: Any
    score: Score

    @property
    def task(self) -> str:
        return self.objs["task"].name

    def check(self, given: frozenset[str]) -> None:
        """Refuse, in one line, the first option of ``given`` (command-line names) that does not apply."""
        unusable = sorted(given - self.options)
        if unusable:
            raise DeployError(f"{unusable[0]} does not apply to a task={self.task} run (it takes: "
                              f"{', '.join(o for o in OPTIONS if o in self.options) or 'no options'})")

    @abstractmethod
    def evaluate(self, opts: Options) -> dict[str, Any]:
        """Every end in this process, messages as bytes in memory (``dcomm-eval``)."""

    @abstractmethod
    def deploy(self, opts: Options) -> dict[str, Any]:
        """Every end in its own OS process, messages over ZeroMQ on 127.0.0.1 (``dcomm-deploy``)."""

    @abstractmethod
    def robustness(self, faults: FaultConfig, *, episodes: int, seed: int) -> dict[str, Any]:
        """One evaluation under ``faults``: :attr:`score`'s key and what else the task reports for
        ``robustness.json``, plus the counts ``erased`` and ``received`` of messages."""

    @abstractmethod
    def summary(self, out: Mapping[str, Any]) -> str:
        """The command's last line for its output ``out`` (without the program name)."""


def run_objects(path: str | Path) -> dict[str, Any]:
    """The config objects of the finished run in ``path`` (:class:`DeployError` if it is not one)."""
    import dataclasses
    from types import SimpleNamespace

    from dcomm.registry import REGISTRIES, load_plugins
    from dcomm.runs import RUN_INFO

    path = Path(path)
    info_file, model_file = path / RUN_INFO, path / "model.pt"
    if not info_file.is_file() or not model_file.is_file():
        raise DeployError(f"{path}: not a finished run (needs {RUN_INFO} and {model_file.name})")
    load_plugins()
    try:
        config = json.loads(info_file.read_text())["config"]
        objs: dict[str, Any] = {}
        for group, values in config.items():
            if group == "data" and isinstance(values, dict):  # a plain section, no schema
                objs[group] = SimpleNamespace(**values)
            if not isinstance(values, dict) or group not in REGISTRIES or "name" not in values:
                continue
            entry = REGISTRIES[group][values["name"]]
            known = {f.name for f in dataclasses.fields(entry.config)}
            objs[group] = entry.config(**{k: v for k, v in values.items() if k in known})
    except (ValueError, KeyError, TypeError) as exc:
        raise DeployError(f"{info_file}: unreadable config ({exc})") from exc
    if "task" not in objs:
        raise DeployError(f"{info_file}: unreadable config (no task)")
    return objs


def load_run(path: str | Path) -> Trained:
    """The finished run in ``path``, loaded by its task's execution module."""
    from dcomm.registry import TASKS

    path = Path(path)
    objs = run_objects(path)
    name = objs["task"].name
    module = getattr(TASKS[name].cls, "execution", None)
    if module is None:
        raise DeployError(f"{path}: task={name} runs do not execute apart (its Task names no execution module)")
    return importlib.import_module(module).load(path, objs)


__all__ = ["DeployError", "OPTIONS", "Options", "Score", "Trained", "load_run", "run_objects"]
