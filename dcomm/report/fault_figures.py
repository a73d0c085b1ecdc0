"""Scores against channel faults: the ``robustness.json`` of each run (``dcomm-robustness``), as a table and
a figure per task with a panel per fault kind, one line per arm (mean over its seeds, 95% t interval). What
is scored comes from the task's report module (``ROBUSTNESS``, see :mod:`dcomm.report.sections`)."""

from __future__ import annotations

import json
import logging
import math
from pathlib import Path
from typing import Any, Optional, Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from dcomm.report.arms import Arm, of_task  # noqa: E402
from dcomm.report.figures import Figure, Style  # noqa: E402
from dcomm.report.stats import mean_ci  # noqa: E402
from dcomm.report.tables import Table  # noqa: E402

log = logging.getLogger(__name__)
FILE = "robustness.json"
RECEIVERS = ((FILE, ""), ("robustness_hold.json", ", receiver holds"))  # dcomm-robustness, and with --hold
KINDS = (("flip", "bit flip rate p (both directions)"), ("erase", "erasure rate"))
Robustness = tuple[str, str, str]  # a task's ROBUSTNESS: (score key, axis label, what was measured)


def read(run_path: Path, file: str = FILE) -> Optional[list[dict[str, Any]]]:
    """The rows of a run's ``robustness.json`` (or another of :data:`RECEIVERS`), or None."""
    path = Path(run_path) / file
    if not path.is_file():
        return None
    try:
        rows = json.loads(path.read_text())["rows"]
        return [r for r in rows if r.get("fault") in dict(KINDS)]
    except (OSError, ValueError, KeyError, TypeError) as exc:
        log.warning("%s: unreadable %s (%s); left out", path.parent, file, exc)
        return None


def recorded_score(arms: Sequence[Arm]) -> Optional[Robustness]:
    """The score ``dcomm-robustness`` recorded in the first measured run's ``robustness.json``
    (``score``: key, label, what), for a task whose report module names none; None if no run says."""
    for a in arms:
        for run in a.finished:
            for file, _ in RECEIVERS:
                path = run.path / file
                if path.is_file():
                    try:
                        score = json.loads(path.read_text()).get("score") or {}
                        return str(score["key"]), str(score["label"]), str(score["what"])
                    except (OSError, ValueError, KeyError, TypeError, AttributeError):
                        continue
    return None


def _series(arm: Arm, file: str = FILE) -> dict[tuple[str, float], list[dict[str, Any]]]:
    out: dict[tuple[str, float], list[dict[str, Any]]] = {}
    for run in arm.finished:
        for row in read(run.path, file) or []:
            out.setdefault((row["fault"], float(row["rate"])), []).append(row)
    return out


def measured(arms: Sequence[Arm], file: str = FILE) -> list[Arm]:
    """The arms with at least one run measured by ``dcomm-robustness`` (into ``file``)."""
    return [a for a in arms if any((r.path / file).is_file() for r in a.finished)]


def _lines(arms: Sequence[Arm]) -> list[tuple[Arm, str, str]]:
    """``(arm, file, label suffix)`` of every measured arm and receiver (zeros first, then holding)."""
    return [(a, file, suffix) for file, suffix in RECEIVERS for a in measured(arms, file)]


def robustness_table(arms: Sequence[Arm], task: str, score: Robustness) -> Optional[Table]:
    """The task's ``score`` and the erased fraction per arm, fault kind and rate."""
    key, name, what = score
    rows = []
    for arm, file, suffix in _lines(of_task(arms, task)):
        for (kind, rate), got in sorted(_series(arm, file).items()):
            s = mean_ci([g[key] for g in got])
            rows.append({"arm": arm.label + suffix, "fault": kind, "rate": rate, "seeds": s.n, key: s.mean, f"{key}_ci95": s.ci,
                         "erased_fraction": float(sum(g["erased_fraction"] for g in got) / len(got))})
    if not rows:
        return None
    md = [("arm", lambda r: r["arm"]), ("fault", lambda r: r["fault"]), ("rate", lambda r: f"{r['rate']:g}"),
          ("seeds", lambda r: str(r["seeds"])),
          (name, lambda r: f"{r[key]:.3f}" + (f" ± {r[key + '_ci95']:.3f}" if r["seeds"] > 1 else "")),
          ("messages erased", lambda r: f"{r['erased_fraction']:.1%}")]
    return Table(f"robustness_{task}", f"{task}: {name} against channel faults at execution",
                 f"`dcomm-robustness` ({what}), mean ± 95% t interval over seeds, and the fraction of messages a "
                 "receiver read as erased (a frame that fails its CRC-16 or is lost reads as zeros; with \"receiver holds\" "
                 "(`--hold`) as the sender's last intact message).", rows, md)


def fig_robustness(arms: Sequence[Arm], task: str, score: Robustness, out: Path,
                   styles: Optional[dict[str, Style]] = None) -> Optional[Figure]:
    """A panel per fault kind: the task's ``score`` against the rate, a line per arm."""
    key, name, _ = score
    lines = _lines(of_task(arms, task))
    if not lines:
        return None
    rows = math.ceil(len(lines) / 2)  # the legend, two entries a row, under the panels
    fig, axes = plt.subplots(1, len(KINDS), figsize=(10, 3.8 + 0.22 * rows), sharey=True)
    for ax, (kind, xlabel) in zip(axes, KINDS):
        for i, (arm, file, suffix) in enumerate(lines):
            points = sorted((rate, mean_ci([g[key] for g in got]))
                            for (k, rate), got in _series(arm, file).items() if k == kind)
            if not points:
                continue
            style = (styles or {}).get(arm.key)
            x = [p for p, _ in points]
            y = [s.mean for _, s in points]
            ci = [0.0 if s.n < 2 else s.ci for _, s in points]
            held = file != FILE  # the same arm's colour, dotted and hollow
            n = sum((r.path / file).is_file() for r in arm.finished)
            ax.errorbar(x, y, yerr=ci, label=f"{arm.label}{suffix} (n={n})", capsize=3,
                        color=style.color if style else f"C{i}", marker=style.marker if style else "o",
                        linestyle=":" if held else (style.linestyle if style else "-"),
                        mfc="none" if held else None)
        ax.set_xlabel(xlabel)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel(name)
    handles, labels = axes[0].get_legend_handles_labels()
    bottom = (0.22 * rows + 0.05) / (3.8 + 0.22 * rows)
    fig.legend(handles, labels, loc="lower center", ncol=2, fontsize=7, frameon=False)
    fig.suptitle(f"{task}: {name} against channel faults at execution")
    fig.tight_layout(rect=(0, bottom, 1, 1))
    path = out / f"fig_robustness_{task}.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return Figure(path, f"{task}: {name} against channel faults",
                  "Each run evaluated by `dcomm-robustness` with faults on every link; mean over seeds with a "
                  "95% t interval. A run's label says which faults it trained under; \"receiver holds\" lines "
                  "(dotted) read an erased message as the sender's last intact one (`dcomm-robustness --hold`).")


__all__ = ["FILE", "RECEIVERS", "Robustness", "fig_robustness", "measured", "read", "robustness_table"]
