"""Which tables and figures a task's page gets: those of its report module, or the generic ones.

A task names its report module on its class (:attr:`dcomm.tasks.base.Task.report`, a dotted path such as
``"mypackage.report"``). The module exposes ``sections(arms, ctx) -> (tables, figures)``, given the task's
arms and a :class:`Context`, and optionally ``ROBUSTNESS = (score key, axis label, what was measured)``,
which adds the channel-fault table and figure of :mod:`dcomm.report.fault_figures`. Such a task's
every-metric table is written as CSV only ("all metrics"). A task without a report module, or one not
registered here (a plugin not loaded), gets that table on the page and its train.csv curves.
"""

from __future__ import annotations

import importlib
import logging
from dataclasses import dataclass, field
from pathlib import Path
from types import ModuleType
from typing import Optional, Sequence

from dcomm.report.arms import Arm, of_task
from dcomm.report.collect import Run, Sweep
from dcomm.report.fault_figures import Robustness, fig_robustness, recorded_score, robustness_table
from dcomm.report.figures import Figure, Style, fig_curves
from dcomm.report.tables import Table, metrics_table

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Context:
    """What a task's sections draw on besides its arms."""

    task: str  # the task's registered name
    out: Path  # the report's folder: figures are written here
    styles: dict[str, Style]  # every arm's style (by Arm.key), the same in every figure of the report
    sweeps: Sequence[Sweep] = ()  # the sweeps reported on (Optuna fronts, expected jobs)


@dataclass
class Sections:
    """A task's part of the page, in page order; ``all_metrics``: tables written as CSV only."""

    tables: list[Table] = field(default_factory=list)
    figures: list[Figure] = field(default_factory=list)
    all_metrics: list[Table] = field(default_factory=list)


def _load_tasks() -> None:
    from dcomm.registry import load_plugins

    try:
        load_plugins()
    except ImportError as exc:  # the page is still written: tasks not loaded get the generic sections
        log.warning("dcomm-report: %s", exc)


def report_module(task: str) -> Optional[ModuleType]:
    """The report module the task's class names, or None (no module named, or no such task registered)."""
    from dcomm.registry import TASKS

    _load_tasks()
    if task not in TASKS or TASKS[task].cls is None:
        return None
    path = getattr(TASKS[task].cls, "report", None)
    return importlib.import_module(path) if path else None


def robustness(task: str) -> Optional[Robustness]:
    """The task's ``ROBUSTNESS`` (score key, axis label, what), or None."""
    return getattr(report_module(task), "ROBUSTNESS", None)


def upgrade(run: Run) -> None:
    """Rename, in place, the metrics of a run written before the vocabulary of ``docs/bits.md``: the
    task's report module's ``LEGACY`` maps an earlier name to its name now, or to None for a figure
    whose meaning changed (dropped, so it never passes for the new one). A run that records its
    ``framed_format`` is of the new vocabulary already."""
    m = run.metrics
    legacy = getattr(report_module(run.task), "LEGACY", None) if run.task and m else None
    if not legacy or "framed_format" in m:
        return
    m = dict(m)
    for old in [k for k, new in legacy.items() if new is None and k in m]:
        del m[old]
    for old, new in legacy.items():
        if new is not None and old in m:
            m.setdefault(new, m.pop(old))
    run.metrics = m


def task_sections(task: str, arms: Sequence[Arm], ctx: Context) -> Sections:
    """The tables and figures of one task's arms (those of ``arms`` with ``task``; ``"?"``: unknown)."""
    mine = of_task(arms, task)
    module = report_module(task)
    out = Sections()
    if module is not None:
        tables, figures = module.sections(mine, ctx)
        out.tables += tables
        out.figures += figures
    score = getattr(module, "ROBUSTNESS", None) or recorded_score(mine)
    if score is not None:
        t = robustness_table(mine, task, score)
        out.tables += [t] if t is not None else []
        f = fig_robustness(mine, task, score, ctx.out, ctx.styles)
        out.figures += [f] if f is not None else []
    generic = metrics_table(task, mine)
    if generic is not None:
        (out.tables if module is None else out.all_metrics).append(generic)
    if module is None:
        f = fig_curves(task, mine, ctx.out, ctx.styles)
        out.figures += [f] if f is not None else []
    return out


__all__ = ["Context", "Sections", "report_module", "robustness", "task_sections"]
