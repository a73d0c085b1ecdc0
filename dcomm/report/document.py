"""Assemble one report: CSV tables, PNG figures and ``report.md`` that ties them together."""

from __future__ import annotations

import csv
import logging
import os
from pathlib import Path
from typing import Optional

from dcomm.report.arms import Arm, group
from dcomm.report.collect import Collection, Run, age
from dcomm.report.figures import Figure, fig5, fig6, fig_rl, palette, split_rl
from dcomm.report.tables import Table, rl_table, split_cora, table2, table3

log = logging.getLogger(__name__)
RUN_FIELDS = ("val_acc", "test_acc", "expected_bits_per_edge", "payload_bits_per_edge", "wire_bits_per_edge",
              "best_epoch", "epochs_run", "env_steps", "steps_to_target", "eval_success_rate", "eval_len_over_oracle",
              "eval_payload_bits_per_message")


def _rel(path: Path, root: Path) -> str:
    rel = os.path.relpath(path, root)
    return "." if rel == "." else rel


def _ago(seconds: Optional[float]) -> str:
    if seconds is None:
        return "no train.csv"
    for unit, size in (("d", 86400), ("h", 3600), ("min", 60)):
        if seconds >= size:
            return f"train.csv last written {seconds / size:.1f} {unit} ago"
    return f"train.csv last written {seconds:.0f} s ago"


def _has_checkpoint(run: Run) -> bool:
    try:  # written by dcomm.checkpoint when the task saves checkpoints
        from dcomm.checkpoint import CHECKPOINT
    except ImportError:
        return False
    return (run.path / CHECKPOINT).is_file()


def completeness(col: Collection, arms: list[Arm]) -> tuple[str, list[str]]:
    """(status line, Markdown lines) on what is missing: unfinished runs and jobs never started."""
    lines: list[str] = []
    unfinished = [r for r in col.runs if r.status != "finished"]
    never = [(s, job) for s in col.sweeps for job in s.never_started()]
    for s in col.sweeps:
        found = len(s.runs)
        done = sum(r.status == "finished" for r in s.runs)
        exp = s.n_expected
        head = f"- sweep `{_rel(s.path, col.root) if s.path != col.root else s.path}` ({s.sweeper} sweeper): "
        if exp is None:
            lines.append(head + f"{found} job directories, {done} finished (the expected job count is unknown "
                         "for this sweeper)")
        else:
            lines.append(head + f"{exp} expected jobs, {done} finished, {found - done} unfinished, "
                         f"{len(s.never_started())} never started")
    if col.single:
        lines.append(f"- a single run directory ({col.runs[0].status})")
    elif not col.sweeps:
        lines.append(f"- {len(col.runs)} run directories outside any sweep")
    if unfinished:
        lines += ["", "Unfinished runs (a directory but no metrics.json: interrupted, failed or still running). "
                  "Their train.csv rows are in the curves; the tables count finished runs only:", ""]
        lines += [f"- `{_rel(r.path, col.root)}`: {r.rows} rows of train.csv, {_ago(age(r))}"
                  + ("; a checkpoint is there (rerunning the sweep resumes it)" if _has_checkpoint(r) else "")
                  for r in unfinished]
    if never:
        lines += ["", "Jobs never started (in the sweep's job list, no directory):", ""]
        lines += [f"- `{_rel(s.path, col.root)}` {job}" for s, job in never]
    if unfinished or never:
        total = sum(s.n_expected or 0 for s in col.sweeps)
        status = (f"PARTIAL: {len(unfinished)} unfinished, {len(never)} never started"
                  + (f" (of {total} expected jobs)" if total else ""))
    else:
        status = "complete: every run found has its metrics.json" + (
            ", and every expected job ran" if any(s.n_expected for s in col.sweeps) else "")
    return status, lines


def _runs_csv(col: Collection, arms: list[Arm], path: Path) -> None:
    fields = ["arm", "seed", "status", "rows", "path", "overrides", *RUN_FIELDS]
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=fields)
        w.writeheader()
        for a in arms:
            for r in sorted(a.runs, key=lambda r: (r.seed is None, r.seed, str(r.path))):
                m = r.metrics or {}
                w.writerow({"arm": a.label, "seed": r.seed, "status": r.status, "rows": r.rows,
                            "path": _rel(r.path, col.root), "overrides": " ".join(r.overrides or []),
                            **{k: ("" if m.get(k) is None else m.get(k)) for k in RUN_FIELDS}})


def _table_md(t: Table) -> list[str]:
    return [f"## {t.title}", "", t.to_markdown(), "", f"{t.caption} CSV: `{t.name}.csv`.", ""]


def _fig_md(f: Figure, out: Path) -> list[str]:
    return [f"## {f.title}", "", f"![{f.title}]({_rel(f.path, out)})", "", f.caption, ""]


def build_report(col: Collection, out: Path) -> Path:
    """Write every table, figure and ``report.md`` into ``out``; returns the report's path."""
    out.mkdir(parents=True, exist_ok=True)
    arms = group(col.runs)
    t2_arms, t3_arms = split_cora(arms)
    tables = [t for t in (table2(t2_arms), table3(t3_arms), rl_table(arms)) if t is not None]
    for t in tables:
        t.write_csv(out / f"{t.name}.csv")
        log.info("wrote %s", out / f"{t.name}.csv")
    _runs_csv(col, arms, out / "runs.csv")
    lam0 = [a for a in arms if a.desc.task == "cora" and not (a.desc.lam or 0)]
    fig3_arms, fig4_arms = split_rl(arms)
    colors = palette(arms)
    figures = [f for f in (fig5(lam0, out, colors), fig6(arms, col.sweeps, out, bool(t3_arms), colors),
                           fig_rl(fig3_arms, out, "fig3_rl_channels", "Fig. 3: grid task by channel", colors)
                           if fig3_arms else None,
                           fig_rl(fig4_arms, out, "fig4_rl_capacity",
                                  "Fig. 4: grid task by capacity (levels x message length)", colors)
                           if fig4_arms else None)
               if f is not None]
    for f in figures:
        log.info("wrote %s", f.path)
    status, lines = completeness(col, arms)
    md = [f"# dcomm report: `{col.root}`", "",
          f"{len(col.runs)} runs ({len(col.finished)} finished) in {len(arms)} arms"
          f"{f', {len(col.sweeps)} sweep' + ('s' if len(col.sweeps) > 1 else '') if col.sweeps else ''}. "
          f"Status: **{status}**.", "",
          "## Completeness", "", *lines, ""]
    for t in tables:
        md += _table_md(t)
    for f in figures:
        md += _fig_md(f, out)
    md += ["## Arms", "", "Runs are grouped by their overrides minus `seed`; labels come from metrics.json "
           "(or .hydra/config.yaml for unfinished runs). All runs: `runs.csv`.", "",
           "| arm | overrides | finished seeds | unfinished |", "|---|---|---|---|"]
    for a in arms:
        md.append(f"| {a.label} | `{' '.join(a.overrides) or '(none recorded)'}` | "
                  f"{' '.join(str(r.seed) for r in a.finished) or '–'} | {len(a.unfinished) or ''} |")
    path = out / "report.md"
    path.write_text("\n".join(md) + "\n")
    return path
