"""The report's table record (CSV rows and their Markdown), its cells, and the table any task gets: every numeric
metric by arm. A task's own tables live in its report module (:mod:`dcomm.report.sections`)."""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Optional

from dcomm.report.arms import Arm, is_number, key_rank, of_task
from dcomm.report.stats import Summary

# keys of metrics.json that describe a run rather than measure it
DESCRIPTORS = ("seed", "levels", "lam", "message_size", "target_ratio")


@dataclass
class Table:
    """Rows of raw values (written to CSV) and the Markdown view of them."""

    name: str
    title: str
    caption: str
    rows: list[dict[str, Any]]
    markdown: list[tuple[str, Callable[[dict[str, Any]], str]]] = field(default_factory=list)
    transposed: bool = False  # Markdown: a row per column of ``markdown`` (after the first), a column per row

    @property
    def columns(self) -> list[str]:
        cols: list[str] = []
        for row in self.rows:
            cols += [k for k in row if k not in cols and not k.startswith("_")]
        return cols

    def write_csv(self, path: Path) -> None:
        with open(path, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=self.columns, restval="")
            w.writeheader()
            for row in self.rows:
                w.writerow({k: _csv_value(v) for k, v in row.items() if not k.startswith("_")})

    def to_markdown(self) -> str:
        if self.transposed:
            (_, name), *cells = self.markdown
            head = "| | " + " | ".join(name(r).replace("|", "\\|") for r in self.rows) + " |"
            rule = "|---|" + "|".join("---" for _ in self.rows) + "|"
            body = [f"| {h} | " + " | ".join(fn(r) for r in self.rows) + " |" for h, fn in cells]
            return "\n".join([head, rule, *body])
        head = "| " + " | ".join(h for h, _ in self.markdown) + " |"
        rule = "|" + "|".join("---" for _ in self.markdown) + "|"
        body = ["| " + " | ".join(fn(row) for _, fn in self.markdown) + " |" for row in self.rows]
        return "\n".join([head, rule, *body])


def framed_note(arms: list[Arm]) -> str:
    """One sentence, after a space, naming the framed stream of each channel among ``arms`` as its runs
    recorded it (``metrics.json`` ``framed_format``); "" when none did (runs from before it was recorded)."""
    seen: dict[str, str] = {}
    for a in arms:
        for r in a.finished:
            fmt = (r.metrics or {}).get("framed_format")
            if fmt:
                seen.setdefault(a.channel_label or a.channel or "?", str(fmt))
                break
    if not seen:
        return ""
    return " Framed bits: each channel's own stream (" + "; ".join(f"{k}: {v}" for k, v in seen.items()) + ")."


def _csv_value(v: Any) -> Any:
    if isinstance(v, float):
        return "" if math.isnan(v) else repr(v)
    return "" if v is None else v


def fmt_summary(s: Summary, digits: int) -> str:
    if s.n == 0:
        return "–"
    if s.n == 1 or math.isnan(s.ci):
        return f"{s.mean:.{digits}f}"
    return f"{s.mean:.{digits}f} ± {s.ci:.{digits}f}"


def summaries(arm: Arm, keys: tuple[str, ...], prefix: str = "") -> dict[str, Any]:
    """``<key>_mean`` and ``<key>_ci95`` of each metric (CSV), and ``_<key>``: its Summary (Markdown)."""
    row: dict[str, Any] = {}
    for key in keys:
        s = arm.summary(key)
        row[f"{prefix}{key}_mean"], row[f"{prefix}{key}_ci95"] = s.mean, s.ci
        row[f"_{key}"] = s
    return row


def config_columns(arms: list[Arm], always: tuple[str, ...] = ()) -> list[str]:
    """The effective-config keys a table shows per arm: those its labels use or its preset sets, and ``always``,
    where present."""
    keys = {k for a in arms for k, _ in a.parts} | {k for a in arms for k in a.preset_keys if k in a.flat}
    keys |= {k for k in always if any(k in a.flat for a in arms)}
    return sorted(keys, key=key_rank)


def arm_row(arm: Arm, keys: list[str]) -> dict[str, Any]:
    """The columns every table's row of an arm starts with: its name, config ``keys``, seeds and overrides."""
    return {"arm": arm.label, "task": arm.task, "channel": arm.channel, **{k: arm.get(k) for k in keys},
            "n": len(arm.finished), "seeds": " ".join(str(r.seed) for r in arm.finished),
            "unfinished": len(arm.unfinished), "duplicates_merged": len(arm.duplicates),
            "overrides": " ".join(arm.overrides)}


def is_timing(key: str) -> bool:
    """Wall-clock measurements (``train_seconds``, ``env_steps_per_s``): they vary with the machine."""
    k = key.lower()
    return k == "seconds" or k.endswith(("_seconds", "per_s", "_per_second"))


def numeric_metrics(arms: list[Arm]) -> list[str]:
    """Every numeric top-level metrics.json key of the finished runs (descriptors and timings left
    out), in the order first seen."""
    keys: dict[str, None] = {}
    for a in arms:
        for r in a.finished:
            for k, v in r.metrics.items():
                if k not in DESCRIPTORS and not is_timing(k) and is_number(v):
                    keys[k] = None
    return list(keys)


def fmt_auto(s: Summary) -> str:
    """Mean (4 significant digits) ± CI (2), for metrics of unknown scale."""
    if s.n == 0:
        return "–"
    if s.n == 1 or math.isnan(s.ci):
        return f"{s.mean:.4g}"
    return f"{s.mean:.4g} ± {s.ci:.2g}"


def metrics_table(task: str, arms: list[Arm]) -> Optional[Table]:
    """Every numeric metric of a task's arms, mean ± 95% t-CI over seeds: what any task gets."""
    mine = of_task(arms, task)
    keys = numeric_metrics(mine)
    if not mine:
        return None
    cols = config_columns(mine)
    rows = [{**arm_row(a, cols), **summaries(a, tuple(keys))} for a in mine]
    md: list[tuple[str, Callable[[dict[str, Any]], str]]] = [
        ("arm", lambda r: r["arm"]),
        ("n", lambda r: f"{r['n']}" + (f" (+{r['unfinished']} unfinished)" if r["unfinished"] else ""))]
    md += [(k, (lambda key: lambda r: fmt_auto(r[f"_{key}"]))(k)) for k in keys]
    caption = (f"Every numeric metrics.json key of task `{task}` (timings such as `*_seconds` and `*per_s` left "
               "out): mean ± 95% Student-t CI over the finished seeds (n).")
    name = "".join(c if c.isalnum() or c in "-_" else "_" for c in task)
    t = Table(f"{name}_metrics", f"{task}: all metrics by arm", caption, rows, md)
    if len(keys) > 6 and len(mine) <= 8:  # long and narrow reads better turned: a row per metric
        t.transposed = True
    return t
