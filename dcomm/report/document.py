"""Assemble one report: CSV tables, PNG figures and ``report.md`` that ties them together.

The page names no absolute path of the machine that wrote it: runs and sweeps are given relative to
the directory reported on (by its name), figures and tables relative to the report.
"""

from __future__ import annotations

import csv
import datetime as dt
import json
import logging
import os
import subprocess
from pathlib import Path
from typing import Any, Optional

from dcomm.report.arms import Arm, group, key_rank, task_of
from dcomm.report.collect import Collection, Run, age, public_overrides, public_value
from dcomm.report.figures import Figure, palette
from dcomm.report.provenance import markdown as provenance_md
from dcomm.report.provenance import provenance
from dcomm.report.sections import Context, task_sections, upgrade
from dcomm.report.tables import Table

log = logging.getLogger(__name__)
RUN_FIELDS = ("val_acc", "test_acc", "expected_bits_per_edge", "payload_bits_per_edge", "framed_bits_per_edge",
              "huffman_bits_per_edge", "entropy_bits_per_edge", "rate_bits_per_edge", "prior_bits", "best_epoch",
              "epochs_run", "env_steps", "steps_to_target", "eval_success_rate", "eval_len_over_oracle",
              "eval_payload_bits_per_message")
CHECKPOINT = "checkpoint.pt"  # dcomm.checkpoint.CHECKPOINT (not imported: that pulls in torch)


def _rel(path: Path, root: Path) -> str:
    rel = os.path.relpath(path, root)
    return "." if rel == "." else rel


def _name(root: Path) -> str:
    """The directory reported on, as the page calls it (its name, never its absolute path)."""
    return Path(os.path.abspath(root)).name or "."


def _where(path: Path, col: Collection) -> str:
    """A run or sweep directory as the page names it: ``<root name>/<path relative to it>``."""
    rel = _rel(path, col.root)
    return _name(col.root) if rel == "." else f"{_name(col.root)}/{rel}"


def _ago(seconds: Optional[float]) -> str:
    if seconds is None:
        return "no train.csv"
    for unit, size in (("d", 86400), ("h", 3600), ("min", 60)):
        if seconds >= size:
            return f"train.csv last written {seconds / size:.1f} {unit} ago"
    return f"train.csv last written {seconds:.0f} s ago"


def _has_checkpoint(run: Run) -> bool:
    return (run.path / CHECKPOINT).is_file()


def _report_git() -> Optional[dict[str, Any]]:
    """The commit of the dcomm checkout writing the report (None outside git)."""
    repo = Path(__file__).resolve().parents[2]

    def git(*args: str) -> Optional[str]:
        try:
            out = subprocess.run(["git", "-C", str(repo), *args], capture_output=True, text=True, timeout=10)
        except (OSError, subprocess.TimeoutExpired):
            return None
        return out.stdout.strip() if out.returncode == 0 else None

    commit = git("rev-parse", "HEAD")
    if not commit:
        return None
    status = git("status", "--porcelain", "--untracked-files=no")
    return {"commit": commit, "dirty": bool(status)}


def _job_order(run: Run) -> tuple:
    return (str(run.path.parent), run.job_num if run.job_num is not None else -1, run.path.name)


def completeness(col: Collection, arms: list[Arm]) -> tuple[str, list[str]]:
    """(status line, Markdown lines) on what is missing: unfinished runs and jobs never started,
    and which runs repeated another's computation and were merged."""
    lines: list[str] = []
    merged = {id(dup): keep for a in arms for dup, keep in a.duplicates}
    kept = [r for a in arms for r in a.runs]
    unfinished = [r for r in kept if r.status != "finished"]
    never = [(s, job) for s in col.sweeps for job in s.never_started()]
    for s in col.sweeps:
        found = len(s.runs)
        done = sum(r.status == "finished" for r in s.runs)
        exp = s.n_expected
        head = f"- sweep `{_where(s.path, col)}` ({s.sweeper} sweeper): "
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
    if merged:
        many = "y repeats" if len(merged) == 1 else "ies repeat"
        lines += ["", f"Duplicates merged: {len(merged)} run director{many} "
                  "the effective config and seed of another (the same computation: results are bit-identical on "
                  "CPU), so each counts once, a finished one preferred:", ""]
        dups = sorted(((r, merged[id(r)]) for r in col.runs if id(r) in merged), key=lambda p: _job_order(p[0]))
        lines += [f"- `{_where(r.path, col)}` ({r.status}) = `{_where(k.path, col)}` ({k.status}, kept)"
                  for r, k in dups]
    if unfinished:
        lines += ["", "Unfinished runs (a directory but no metrics.json: interrupted, failed or still running). "
                  "Their train.csv rows are in the curves; the tables count finished runs only:", ""]
        lines += [f"- `{_where(r.path, col)}`: {r.rows} rows of train.csv, {_ago(age(r))}"
                  + ("; a checkpoint is there (rerunning the sweep resumes it)" if _has_checkpoint(r) else "")
                  for r in sorted(unfinished, key=_job_order)]
    if never:
        lines += ["", "Jobs never started (in the sweep's job list, no directory):", ""]
        lines += [f"- `{_where(s.path, col)}` {job}" for s, job in never]
    if unfinished or never:
        total = sum(s.n_expected or 0 for s in col.sweeps)
        status = (f"PARTIAL: {len(unfinished)} unfinished, {len(never)} never started"
                  + (f" (of {total} expected jobs)" if total else ""))
    else:
        status = "complete: every run found has its metrics.json" + (
            ", and every expected job ran" if any(s.n_expected for s in col.sweeps) else "")
    return status, lines


def _runs_csv(col: Collection, arms: list[Arm], path: Path) -> None:
    fields = ["arm", "task", "channel", "seed", "status", "rows", "path", "duplicate_of", "overrides", *RUN_FIELDS]
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=fields)
        w.writeheader()
        for a in arms:
            dups = [(r, k) for r, k in a.duplicates]
            for r, keep in [(r, None) for r in a.runs] + dups:
                m = r.metrics or {}
                w.writerow({"arm": a.label, "task": a.task, "channel": a.channel, "seed": r.seed, "status": r.status,
                            "rows": r.rows, "path": _rel(r.path, col.root),
                            "duplicate_of": _rel(keep.path, col.root) if keep is not None else "",
                            "overrides": " ".join(public_overrides(r.overrides)),
                            **{k: ("" if m.get(k) is None else m.get(k)) for k in RUN_FIELDS}})


def _arms_files(arms: list[Arm], out: Path) -> None:
    """``arms.csv`` (one row per arm, every effective-config key a column) and ``arms.json``."""
    keys = sorted({k for a in arms for k in a.flat}, key=key_rank)
    with open(out / "arms.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=["arm", "task", "channel_label", "finished", "unfinished",
                                          "duplicates_merged", *keys])
        w.writeheader()
        for a in arms:
            flat = a.flat
            w.writerow({"arm": a.label, "task": a.task, "channel_label": a.channel_label,
                        "finished": len(a.finished), "unfinished": len(a.unfinished),
                        "duplicates_merged": len(a.duplicates),
                        **{k: json.dumps(flat[k]) if isinstance(flat.get(k), (list, dict))
                           else public_value(flat.get(k, "")) for k in keys}})
    (out / "arms.json").write_text(json.dumps(
        [{"arm": a.label, "task": a.task, "channel_label": a.channel_label, "config": _public(a.config),
          "seeds": [r.seed for r in a.finished]} for a in arms], indent=2, default=str) + "\n")


def _public(v: Any) -> Any:
    if isinstance(v, dict):
        return {k: _public(x) for k, x in v.items()}
    if isinstance(v, list):
        return [_public(x) for x in v]
    return public_value(v)


def _table_md(t: Table) -> list[str]:
    return [f"## {t.title}", "", t.to_markdown(), "", f"{t.caption} CSV: [{t.name}.csv]({t.name}.csv).", ""]


def _fig_md(f: Figure, out: Path) -> list[str]:
    rel = Path(_rel(f.path, out)).as_posix()
    return [f"## {f.title}", "", f"![{f.title}]({rel})", "", f.caption, ""]


def _tasks(arms: list[Arm]) -> list[str]:
    return list(dict.fromkeys(task_of(a) for a in arms))


def build_report(col: Collection, out: Path, title: Optional[str] = None) -> Path:
    """Write every table, figure and ``report.md`` into ``out``; returns the report's path."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    for run in col.runs:
        upgrade(run)
    arms = group(col.runs)
    styles = palette(arms)
    tables: list[Table] = []
    figures: list[Figure] = []
    all_metrics: list[Table] = []
    for task in _tasks(arms):  # each task's own sections (dcomm.report.sections), or the generic ones
        got = task_sections(task, arms, Context(task, out, styles, col.sweeps))
        tables += got.tables
        figures += got.figures
        all_metrics += got.all_metrics
    for t in tables + all_metrics:
        t.write_csv(out / f"{t.name}.csv")
        log.info("wrote %s", out / f"{t.name}.csv")
    _runs_csv(col, arms, out / "runs.csv")
    _arms_files(arms, out)
    for f in figures:
        log.info("wrote %s", f.path)
    status, lines = completeness(col, arms)
    name = _name(col.root)
    n_dups = sum(len(a.duplicates) for a in arms)
    what = "run directory" if col.single else ("sweep" if len(col.sweeps) == 1 and col.sweeps[0].path == col.root
                                               else "directory")
    md = [f"# {title or f'dcomm report: {name}'}", "",
          f"From {what} `{name}`: {len(col.runs)} runs ({len(col.finished)} finished) in {len(arms)} arms"
          f"{f', {len(col.sweeps)} sweep' + ('s' if len(col.sweeps) > 1 else '') if col.sweeps else ''}"
          f"{f', {n_dups} duplicates merged' if n_dups else ''}. Status: **{status}**.", "",
          *provenance_md(provenance(col.runs), _report_git(), dt.datetime.now(dt.timezone.utc)), "",
          "## Completeness", "", *lines, ""]
    for t in tables:
        md += _table_md(t)
    for f in figures:
        md += _fig_md(f, out)
    md += ["## Arms", "", "Runs are grouped by their effective config (what changes results; metrics.json `config`, "
           "or .hydra/config.yaml reduced for unfinished runs) minus the seed. An arm is named by its channel "
           "(`channel_label`) and, where arms of one task share that name, the config keys that tell them apart. "
           "Every arm's whole effective config: [arms.csv](arms.csv), [arms.json](arms.json); every run: "
           "[runs.csv](runs.csv)" + "".join(f", [{t.name}.csv]({t.name}.csv) (all metrics)" for t in all_metrics)
           + ".", "",
           "| arm | task | overrides (first run) | finished seeds | unfinished | merged |", "|---|---|---|---|---|---|"]
    for a in arms:
        md.append(f"| {a.label} | {task_of(a)} | `{' '.join(a.overrides) or '(none recorded)'}` | "
                  f"{' '.join(str(r.seed) for r in a.finished) or '–'} | {len(a.unfinished) or ''} | "
                  f"{len(a.duplicates) or ''} |")
    path = out / "report.md"
    path.write_text("\n".join(md) + "\n")
    return path


__all__ = ["build_report", "completeness"]
