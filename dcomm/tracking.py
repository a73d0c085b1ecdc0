"""Tracking: TorchRL's loggers (CSV always, plus wandb or TensorBoard), telemetry off, progress bars.

Each ``logger`` option is a config dataclass with a ``build`` method, registered under its name
(:func:`dcomm.registry.register_config`). Every run logs its rows through
:class:`Tracker`, a thin hub over :mod:`torchrl.record.loggers`: a
:class:`~torchrl.record.loggers.CSVLogger` under ``<run>/logs/csv/`` always, and the ``logger``
group's choice next to it (``<run>/logs/wandb/``, ``<run>/logs/tensorboard/``). The tracker's
state goes into every checkpoint, so a resumed run continues the same logs: the CSV files are cut
back to the checkpoint's rows, TensorBoard purges later events, wandb reuses the run id.

wandb runs offline unless told otherwise: ``WANDB_MODE`` is set from ``logger.mode`` only where the
environment does not already set it (``WANDB_MODE=disabled`` from tests or CI wins), before
``wandb.init``.

TorchRL's loggers, wandb, TensorBoard and tqdm are imported where a run builds or uses them, not at
import: the ``dcomm`` command imports this module (telemetry, the ``logger`` schemas) before its
pre-flight, which must refuse a bad command line without paying for them.
"""

from __future__ import annotations

import copy
import logging
import math
import os
import sys
from contextlib import contextmanager, nullcontext
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import TYPE_CHECKING, Any, Iterator, List, Literal, Mapping, Optional

from dcomm.io import write_atomic
from dcomm.registry import register_config
from dcomm.validate import one_of

if TYPE_CHECKING:
    from torchrl.record.loggers import Logger
    from tqdm import tqdm

log = logging.getLogger(__name__)
LoggerName = Literal["csv", "tensorboard", "wandb"]
WandbMode = Literal["offline", "online", "disabled"]
WANDB_MODES: tuple[WandbMode, ...] = ("offline", "online", "disabled")
# Set (where unset) once at CLI start: no library reports usage or crashes anywhere.
TELEMETRY_OFF: dict[str, str] = {
    "RAY_USAGE_STATS_ENABLED": "0",  # ray (launcher=ray)
    "WANDB_ERROR_REPORTING": "false",  # wandb's Sentry crash reports
    "DO_NOT_TRACK": "1",  # the cross-tool convention (mlflow, gradio, ...)
    "HF_HUB_DISABLE_TELEMETRY": "1",  # huggingface_hub, if anything pulls it in
    "MLFLOW_DISABLE_TELEMETRY": "true",  # mlflow >= 3 (TorchRL's MLFlowLogger is not used)
}
CORE_PACKAGES = ("torch", "torchrl", "tensordict", "hydra-core", "omegaconf", "torch-geometric", "wandb", "numpy")


def disable_telemetry() -> dict[str, str]:
    """Set every :data:`TELEMETRY_OFF` variable that the environment leaves unset; returns them."""
    for key, value in TELEMETRY_OFF.items():
        os.environ.setdefault(key, value)
    return {k: os.environ[k] for k in TELEMETRY_OFF}


@register_config("logger", "csv")
@dataclass
class CsvLoggerConfig:
    """Schema of ``conf/logger/csv.yaml``: TorchRL's CSVLogger only."""

    name: str

    def build(self, log_dir: Path, run_name: str, info: Mapping[str, Any], state: Mapping[str, Any] | None
              ) -> Optional[Logger]:
        return None  # the tracker's CSV logger is always there


@register_config("logger", "tensorboard")
@dataclass
class TensorboardLoggerConfig:
    """Schema of ``conf/logger/tensorboard.yaml``: CSV plus TensorBoard event files."""

    name: str

    def build(self, log_dir: Path, run_name: str, info: Mapping[str, Any], state: Mapping[str, Any] | None
              ) -> Optional[Logger]:
        purge = int(state["step"]) + 1 if state else None
        return _resumable_tensorboard_logger()("tensorboard", str(log_dir), purge_step=purge)


@register_config("logger", "wandb")
@dataclass
class WandbLoggerConfig:
    """Schema of ``conf/logger/wandb.yaml``: CSV plus Weights & Biases (offline by default)."""

    name: str
    mode: str
    project: str
    entity: Optional[str]
    group: Optional[str]
    tags: List[str]

    def __post_init__(self) -> None:
        one_of("logger.mode", self.mode, WANDB_MODES)

    def build(self, log_dir: Path, run_name: str, info: Mapping[str, Any], state: Mapping[str, Any] | None
              ) -> Optional[Logger]:
        env = os.environ.get("WANDB_MODE")
        if env is None:
            os.environ["WANDB_MODE"] = self.mode  # before wandb.init: mode= alone still probes the network
        elif env != self.mode:
            log.info("wandb: WANDB_MODE=%s from the environment wins over logger.mode=%s", env, self.mode)
        import wandb
        from torchrl.record.loggers import WandbLogger

        saved = (state or {}).get("wandb", {}).get("local", {}).get("id")
        logger = WandbLogger(run_name, save_dir=str(log_dir), id=saved, project=self.project, entity=self.entity,
                             group=self.group or info.get("group"), tags=list(self.tags), config=dict(info),
                             log_env_packages=False, settings=wandb.Settings(quiet=True))
        log.info("wandb %s run %s in %s", os.environ["WANDB_MODE"], logger.experiment.id, logger.experiment.dir)
        return logger


@cache
def _resumable_tensorboard_logger() -> type:
    """The class :data:`ResumableTensorboardLogger`, defined on first use (TorchRL imported then)."""
    from torchrl.record.loggers import TensorboardLogger

    class ResumableTensorboardLogger(TensorboardLogger):
        """TorchRL's TensorBoard logger whose writer drops events at or after ``purge_step`` (resume)."""

        def __init__(self, exp_name: str, log_dir: str, purge_step: int | None = None) -> None:
            self._purge_step = purge_step
            super().__init__(exp_name=exp_name, log_dir=log_dir)

        def _create_experiment(self):
            from torch.utils.tensorboard import SummaryWriter

            return SummaryWriter(log_dir=os.path.join(self.log_dir, self.exp_name), purge_step=self._purge_step)

    ResumableTensorboardLogger.__module__ = __name__
    return ResumableTensorboardLogger


def __getattr__(name: str) -> Any:
    if name == "ResumableTensorboardLogger":  # built on first access: importing it imports TorchRL
        return _resumable_tensorboard_logger()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def _flat(obj: Any, prefix: str = "") -> dict[str, Any]:
    if isinstance(obj, Mapping):
        out: dict[str, Any] = {}
        for k, v in obj.items():
            out.update(_flat(v, f"{prefix}{k}."))
        return out
    value = obj if isinstance(obj, (int, float, str, bool)) else str(obj)
    return {prefix[:-1]: value}


def _scalars(row: Mapping[str, Any]) -> dict[str, float]:
    return {k: float(v) for k, v in row.items() if isinstance(v, (int, float))}


class Tracker:
    """Scalars to every logger of a run, at integer steps; its state rides in the checkpoints.

    Args:
        cfg: the ``logger`` group's config (None: CSV only).
        out_dir: the run directory; logs go to ``out_dir/logs``.
        info: the run's record (``run_info.json``): hyperparameters of every logger, wandb's config.
        state: :meth:`state_dict` of the checkpoint being resumed, or None for a fresh run.
    """

    def __init__(self, cfg: Any, out_dir: Path, info: Mapping[str, Any] | None = None,
                 state: Mapping[str, Any] | None = None) -> None:
        self.dir = Path(out_dir) / "logs"
        self.step = int(state["step"]) if state else 0
        info = dict(info or {})
        if state:
            self._rewind_csv(state["csv"]["local"]["scalars"])
        from torchrl.record.loggers import CSVLogger

        self.loggers: dict[str, Logger] = {"csv": CSVLogger("csv", log_dir=str(self.dir))}
        extra = cfg.build(self.dir, Path(out_dir).name, info, state) if cfg is not None else None
        if extra is not None:
            self.loggers[cfg.name] = extra
        if state:
            for name, logger in self.loggers.items():
                if name in state:
                    logger.load_state_dict(state[name])
        if info:  # wandb got the whole record as its run config; the others a flat digest
            hparams = {k: v for k, v in info.items() if k != "packages"}
            hparams["packages"] = {k: v for k, v in info.get("packages", {}).items() if k in CORE_PACKAGES}
            for name, logger in self.loggers.items():
                if name != "wandb":
                    logger.log_hparams(_flat(hparams))

    def _rewind_csv(self, scalars: Mapping[str, list]) -> None:
        """Rewrite each ``scalars/<name>.csv`` to the rows the checkpoint knew; drop later files."""
        root = self.dir / "csv" / "scalars"
        for path in sorted(root.rglob("*.csv")) if root.is_dir() else []:
            name = path.relative_to(root).with_suffix("").as_posix()
            if name in scalars:
                write_atomic(path, "".join(f"{step},{value}\n" for step, value in scalars[name]))
            else:
                path.unlink()

    def log(self, row: Mapping[str, Any], step: int, prefix: str = "") -> None:
        """Log the numeric entries of ``row`` at ``step`` (epoch or env step) to every logger."""
        self.step = max(self.step, int(step))
        values = {f"{prefix}{k}": v for k, v in _scalars(row).items()}
        for logger in self.loggers.values():
            logger.log_metrics(values, step=int(step))

    def log_final(self, metrics: Mapping[str, Any]) -> None:
        """The run's final numeric metrics as ``final/<key>`` at the last step."""
        self.log({k: v for k, v in metrics.items() if not isinstance(v, bool) and k != "seed"}, self.step,
                 prefix="final/")

    def state_dict(self) -> dict[str, Any]:
        """Counters and (CSV) logged rows, copied: later logging does not change a taken state."""
        return copy.deepcopy({"step": self.step, **{name: lg.state_dict() for name, lg in self.loggers.items()}})

    def __enter__(self) -> "Tracker":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def close(self) -> None:
        for logger in self.loggers.values():
            logger.shutdown()
        if "wandb" in self.loggers:
            import wandb

            wandb.teardown()  # stop the wandb-core service process this run started


def progress_enabled(flag: bool | None) -> bool:
    """``flag`` if set; otherwise on when stderr is a terminal and ``CI`` is unset (or 0/false)."""
    if flag is not None:
        return bool(flag)
    ci = os.environ.get("CI", "").strip().lower() not in ("", "0", "false", "no")
    return sys.stderr.isatty() and not ci


@contextmanager
def progress_bar(flag: bool | None, **kwargs: Any) -> Iterator[tqdm]:
    """A tqdm bar on stderr (disabled unless :func:`progress_enabled`); log lines print above it."""
    from tqdm import tqdm

    show = progress_enabled(flag)
    bar = tqdm(disable=not show, file=sys.stderr, dynamic_ncols=True, **kwargs)
    from tqdm.contrib.logging import logging_redirect_tqdm

    try:
        with logging_redirect_tqdm() if show else nullcontext():
            yield bar
    finally:
        bar.close()


def postfix(**values: float) -> str:
    """``key=value`` pairs for a bar's postfix, 4 significant digits, NaN as ``-``."""
    return " ".join(f"{k}={'-' if (isinstance(v, float) and math.isnan(v)) else f'{v:.4g}'}" for k, v in values.items())


__all__ = ["CsvLoggerConfig", "TensorboardLoggerConfig", "Tracker", "WandbLoggerConfig",
           "disable_telemetry", "postfix", "progress_bar", "progress_enabled"]
