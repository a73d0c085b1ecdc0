"""The task protocol: what one experiment computes, and nothing of how a run is kept.

:class:`dcomm.runner.Experiment` owns the run lifecycle (seed and threads, checkpoints, resume,
loggers, ``train.csv``, the progress bar, ``metrics.json`` and ``model.pt``); a :class:`Task` only
builds its objects, trains one iteration at a time, evaluates, and hands over its state. A task
touches no files and no loggers: it returns rows and metrics.

A new task is a package ``dcomm/tasks/<name>/`` (or any importable module, see
:func:`dcomm.registry.load_plugins`) that registers its class and config dataclasses::

    @register_config("train", "mytrain")
    @dataclass
    class MyTrainConfig:
        name: str = "mytrain"
        steps: int = 100
        threads: int = 0            # read by the runner
        checkpoint_every: int = 0   # read by the runner (iterations; 0: never)

    @TASKS.register("mytask", MyTaskConfig)
    class MyTask(Task):
        fields = ["step", "loss"]
        ...

plus its YAML ``conf/task/<name>.yaml`` selecting its groups (see ``conf/task/gridnav.yaml``).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any, Callable, ClassVar, Mapping, Optional

Objects = Mapping[str, Any]  # config group -> its config dataclass (dcomm.config.to_objects)


class Task(ABC):
    """One experiment, driven by the runner.

    The runner seeds torch (``torch.manual_seed(seed)``) and sets the thread count, then builds the
    task (``from_config``), restores :meth:`load_state_dict` when resuming, and calls
    :meth:`train_iteration` until :attr:`finished`; then :meth:`final_metrics` and
    :meth:`model_state`. Between iterations it may checkpoint :meth:`state_dict` (every
    ``train.checkpoint_every`` iterations).

    Class attributes:
        fields: the columns of ``train.csv`` (the rows :meth:`train_iteration` returns).
        step_key: the row column the loggers use as their step (epoch, env steps, ...).
        unit: the unit of :attr:`position` and :attr:`total`, for the progress bar
            (``unit_scale``: show it with k/M prefixes).
        summary_keys: metrics printed on the run's final log line.
    """

    fields: ClassVar[list[str]]
    step_key: ClassVar[str]
    unit: ClassVar[str] = "it"
    unit_scale: ClassVar[bool] = False
    summary_keys: ClassVar[tuple[str, ...]] = ()
    registry_name: ClassVar[str] = ""

    #: how a trained run executes apart, as the dotted path of the task's execution module (e.g.
    #: ``"dcomm.tasks.cora.deploy"``), whose ``load(path, objs)`` returns a
    #: :class:`dcomm.deploy.base.Trained`; None: it does not (dcomm-eval, dcomm-deploy and
    #: dcomm-robustness refuse it in one line). A path, not a class, so training never imports deploy.
    execution: ClassVar[Optional[str]] = None
    #: the task's report sections, as the dotted path of a module with
    #: ``sections(arms, ctx) -> (tables, figures)`` (:mod:`dcomm.report.sections`); None: the generic
    #: metrics table and training curves only. A path, so training never imports report.
    report: ClassVar[Optional[str]] = None

    #: overrides that make a run of this task take seconds (the test over every registered task
    #: trains, resumes, reports, evaluates and deploys one)
    smoke: ClassVar[tuple[str, ...]] = ()

    #: the channel the task's messages cross, if any (its label goes into metrics.json)
    channel: Optional[Any] = None
    #: the run's training seconds so far, resumed sessions included (set by the runner)
    clock: Callable[[], float] = staticmethod(lambda: 0.0)  # type: ignore[assignment]

    @classmethod
    @abstractmethod
    def from_config(cls, objs: Objects, seed: int) -> "Task":
        """Build everything the task needs (data, channel, model, optimizer)."""

    # -- progress ---------------------------------------------------------------------------
    @property
    @abstractmethod
    def iteration(self) -> int:
        """Training iterations done (the checkpoint cadence counts these)."""

    @property
    @abstractmethod
    def position(self) -> int:
        """Progress in :attr:`unit` (epochs, env steps)."""

    @property
    @abstractmethod
    def total(self) -> int:
        """The :attr:`position` at which training ends at the latest."""

    @property
    @abstractmethod
    def finished(self) -> bool:
        """Whether training is over (budget spent, early stop, target reached)."""

    def describe(self) -> str:
        """A short name for the progress bar."""
        return self.registry_name

    # -- the work ---------------------------------------------------------------------------
    @abstractmethod
    def train_iteration(self) -> Optional[dict[str, Any]]:
        """Train one iteration; return a ``train.csv`` row (keys :attr:`fields`) or None."""

    def postfix(self) -> dict[str, float]:
        """A few numbers for the progress bar after the last row."""
        return {}

    def log_line(self, row: Mapping[str, Any]) -> Optional[str]:
        """A progress line for ``row`` (None: say nothing)."""
        return None

    @abstractmethod
    def final_metrics(self) -> dict[str, Any]:
        """Evaluate the trained model and return the run's metrics (the runner adds seed, task,
        channel, config and timing)."""

    # -- state ------------------------------------------------------------------------------
    @abstractmethod
    def state_dict(self) -> dict[str, Any]:
        """Everything a resumed run needs to continue this one exactly (torch's global RNG aside:
        the runner keeps it)."""

    @abstractmethod
    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore :meth:`state_dict`."""

    @abstractmethod
    def model_state(self) -> dict[str, Any]:
        """What ``model.pt`` keeps of the finished run (weights, channel state)."""


__all__ = ["Objects", "Task"]
