"""The run lifecycle, once for every task: :class:`Experiment` (BenchMARL's ``Experiment`` is the model).

It seeds torch and sets the thread count, builds the task, restores an atomic checkpoint when
resuming, drives :meth:`Task.train_iteration` with the loggers, ``train.csv`` and the progress bar,
checkpoints every ``train.checkpoint_every`` iterations, and at the end writes ``model.pt`` and
``metrics.json`` and removes the checkpoint. Which runs to skip, resume or start is
:mod:`dcomm.runs`' rule; the task (:class:`dcomm.tasks.base.Task`) touches no files.

Files of a run directory: ``train.csv`` (flushed per row), ``logs/`` (the trackers),
``checkpoint.pt`` (while it runs), ``model.pt`` and ``metrics.json`` (when it finishes).
"""

from __future__ import annotations

import logging
import time
from dataclasses import asdict, is_dataclass
from pathlib import Path
from typing import Any, Mapping, Optional

import torch
from omegaconf import OmegaConf

from dcomm.checkpoint import CHECKPOINT, MODEL_FILE, CheckpointError, Every, load_checkpoint, rng_state, save_checkpoint, set_rng_state
from dcomm.config import effective_config
from dcomm.io import CsvWriter, write_json
from dcomm.registry import TASKS
from dcomm.tasks.base import Objects, Task
from dcomm.tracking import Tracker, postfix, progress_bar

log = logging.getLogger("dcomm.runner")
METRICS = "metrics.json"


def config_dicts(objs: Objects) -> dict[str, Any]:
    """Each group's config as a plain dict (``data`` and ``logger`` aside: they do not change results)."""
    out = {}
    for group, obj in objs.items():
        if group in ("data", "logger"):
            continue
        out[group] = asdict(obj) if is_dataclass(obj) else OmegaConf.to_container(obj, resolve=True)
    return out


class Experiment:
    """One run of one task in ``run_dir``.

    Args:
        objs: each config group's dataclass (:func:`dcomm.config.to_objects`).
        run_dir: the run directory (exists; :mod:`dcomm.runs` planned it).
        seed: seeds torch's global generator before the task is built.
        resume: continue from ``run_dir/checkpoint.pt`` when it exists.
        info: the run's record (``run_info.json``) for the loggers.
        progress: force the progress bar on or off (None: on a terminal only).
    """

    def __init__(self, objs: Objects, run_dir: Path, seed: int, *, resume: bool = False,
                 info: Optional[Mapping[str, Any]] = None, progress: Optional[bool] = None) -> None:
        self.objs, self.run_dir, self.seed = objs, Path(run_dir), int(seed)
        self.resume, self.info, self.progress = resume, info, progress
        self.train = objs["train"]

    def _build(self) -> tuple[Task, Optional[dict[str, Any]]]:
        threads = int(self.train.threads)
        if threads:
            torch.set_num_threads(threads)
        torch.manual_seed(self.seed)
        task = TASKS[self.objs["task"].name].cls.from_config(self.objs, self.seed)
        ckpt = self.run_dir / CHECKPOINT
        state = load_checkpoint(ckpt, task.registry_name) if self.resume and ckpt.is_file() else None
        if state is not None:
            try:
                task.load_state_dict(state["task"])
            except (KeyError, ValueError, RuntimeError) as exc:  # a checkpoint of another config or code
                raise CheckpointError(f"{ckpt}: does not fit this run ({type(exc).__name__}: {exc})") from exc
            set_rng_state(state["rng"])  # last: building the task drew from the generator
            log.info("resuming %s at %s %d", self.run_dir, task.unit, task.position)
        return task, state

    def run(self) -> dict[str, Any]:
        """Train, evaluate and record the run; returns its metrics."""
        task, state = self._build()
        rows = int(state["rows"]) if state else 0
        t0 = time.perf_counter() - (float(state["seconds"]) if state else 0.0)
        task.clock = lambda: time.perf_counter() - t0
        every = Every(self.train.checkpoint_every)
        with Tracker(self.objs.get("logger"), self.run_dir, self.info, state["tracker"] if state else None) as tracker:
            with CsvWriter(self.run_dir / "train.csv", list(task.fields), keep_rows=rows if state else None) as csv, \
                    progress_bar(self.progress, total=task.total, initial=min(task.position, task.total),
                                 desc=task.describe(), unit=task.unit, unit_scale=task.unit_scale) as bar:
                while not task.finished:
                    row = task.train_iteration()
                    if row is not None:
                        csv.write(**row)
                        tracker.log(row, step=int(row[task.step_key]))
                        rows += 1
                        bar.set_postfix_str(postfix(**task.postfix()), refresh=False)
                        line = task.log_line(row)
                        if line:
                            log.info("%s", line)
                    bar.update(min(task.position, task.total) - bar.n)
                    if every.due(task.iteration) and not task.finished:
                        save_checkpoint(self.run_dir / CHECKPOINT, {
                            "kind": task.registry_name, "task": task.state_dict(), "rng": rng_state(),
                            "tracker": tracker.state_dict(), "rows": rows, "seconds": task.clock()})
            seconds = task.clock()
            metrics = self._metrics(task, seconds)
            tracker.log_final(metrics)
        save_checkpoint(self.run_dir / MODEL_FILE, {"kind": task.registry_name, **task.model_state()})
        write_json(self.run_dir / METRICS, metrics)
        (self.run_dir / CHECKPOINT).unlink(missing_ok=True)  # finished: metrics.json is the record now
        return metrics

    def _metrics(self, task: Task, seconds: float) -> dict[str, Any]:
        config = config_dicts(self.objs)
        channel = config.get("channel", {})
        metrics = {"task": task.registry_name, "seed": self.seed, **task.final_metrics()}
        if task.channel is not None:
            metrics["channel_label"] = task.channel.label()
            metrics["framed_format"] = type(task.channel).framed_format  # the stream framed_bits count
        if channel:
            metrics.setdefault("channel", channel.get("name"))
            metrics.setdefault("levels", channel.get("levels"))
        metrics["train_seconds"] = seconds
        metrics["config"] = effective_config(config)
        return metrics


def summary(task_name: str, metrics: Mapping[str, Any]) -> str:
    """The final log line: the task's summary keys that the metrics have."""
    entry = TASKS[task_name] if task_name in TASKS else None
    keys = ("channel", "levels", "lam", *(entry.cls.summary_keys if entry and entry.cls else ()))
    return " ".join(f"{k}={metrics[k]:.4g}" if isinstance(metrics[k], float) else f"{k}={metrics[k]}"
                    for k in dict.fromkeys(keys) if metrics.get(k) is not None)





def run(objs: Objects, run_dir: Path, seed: int, **kwargs: Any) -> dict[str, Any]:
    """``Experiment(objs, run_dir, seed, **kwargs).run()``: one run in ``run_dir`` (created if missing)."""
    Path(run_dir).mkdir(parents=True, exist_ok=True)
    return Experiment(objs, run_dir, seed, **kwargs).run()
__all__ = ["Experiment", "METRICS", "config_dicts", "run", "summary"]
