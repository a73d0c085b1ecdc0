"""Where a report's numbers came from: the code (git commits), when the runs ran and on which machines.

Read from each run's ``run_info.json`` (written by :func:`dcomm.runs.record`): ``sessions`` (one per
launch or resume) with ``started``, ``git`` (``commit``, ``dirty``), ``host``, ``machine`` (``cpu``,
``cores``, ``platform``, ``torch_threads``) and ``env`` (``OMP_NUM_THREADS``); ``config.train.threads``
(the torch threads a task sets, 0 for torch's default); ``python`` and ``packages``.
"""

from __future__ import annotations

import datetime as dt
from collections import Counter
from dataclasses import dataclass, field
from typing import Any, Optional, Sequence

from dcomm.report.collect import Run


@dataclass
class Provenance:
    runs: int  # runs counted
    without_info: int  # of them, runs with no (readable) run_info.json
    commits: Counter = field(default_factory=Counter)  # (commit or None, dirty) -> runs
    first: Optional[dt.datetime] = None
    last: Optional[dt.datetime] = None
    sessions: int = 0
    resumes: int = 0
    machines: Counter = field(default_factory=Counter)  # (host, cpu, cores, usable cores, platform) -> runs
    threads: Counter = field(default_factory=Counter)  # "1 (train.threads)" -> runs
    software: Counter = field(default_factory=Counter)  # "python 3.11.9, torch 2.13.0" -> runs


def _parse(stamp: Any) -> Optional[dt.datetime]:
    if not isinstance(stamp, str):
        return None
    try:
        t = dt.datetime.fromisoformat(stamp)
    except ValueError:
        return None
    return t if t.tzinfo else t.replace(tzinfo=dt.timezone.utc)


def _threads(info: dict[str, Any], session: dict[str, Any]) -> Optional[str]:
    train = (info.get("config") or {}).get("train") or {}
    set_by_task = train.get("threads")
    if isinstance(set_by_task, int) and set_by_task > 0:
        return f"{set_by_task} (train.threads)"
    machine = session.get("machine") or info.get("machine") or {}
    omp = (session.get("env") or {}).get("OMP_NUM_THREADS")
    if machine.get("torch_threads") is not None:
        return f"{machine['torch_threads']} (torch default" + (f", OMP_NUM_THREADS={omp})" if omp else ")")
    if omp:
        return f"OMP_NUM_THREADS={omp}"
    return None


def provenance(runs: Sequence[Run]) -> Provenance:
    p = Provenance(runs=len(runs), without_info=0)
    for r in runs:
        info = r.info
        if not info:
            p.without_info += 1
            continue
        sessions = [s for s in info.get("sessions") or [] if isinstance(s, dict)] or [{}]
        seen_commits, seen_machines, seen_threads = set(), set(), set()
        for s in sessions:
            git = s.get("git") or info.get("git") or {}
            seen_commits.add((git.get("commit"), bool(git.get("dirty"))))
            machine = s.get("machine") or info.get("machine") or {}
            seen_machines.add((s.get("host"), machine.get("cpu"), machine.get("cores"), machine.get("usable_cores"),
                               machine.get("platform")))
            threads = _threads(info, s)
            if threads:
                seen_threads.add(threads)
            t = _parse(s.get("started"))
            if t is not None:
                p.first = t if p.first is None else min(p.first, t)
                p.last = t if p.last is None else max(p.last, t)
            p.sessions += 1 if s else 0
            p.resumes += 1 if s.get("resumed") else 0
        for c in seen_commits:
            p.commits[c] += 1
        for m in seen_machines:
            p.machines[m] += 1
        for t in seen_threads:
            p.threads[t] += 1
        pkgs = info.get("packages") or {}
        soft = [f"python {info['python']}"] if info.get("python") else []
        soft += [f"{name} {pkgs[name]}" for name in ("torch", "torch_geometric", "torchrl") if name in pkgs]
        if soft:
            p.software[", ".join(soft)] += 1
    return p


def _count(n: int, total: int) -> str:
    return "all runs" if n == total else f"{n} run{'s' if n != 1 else ''}"


def _time(t: dt.datetime) -> str:
    return t.astimezone(dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")


def markdown(p: Provenance, report_commit: Optional[dict[str, Any]] = None,
             now: Optional[dt.datetime] = None) -> list[str]:
    """The header lines of a report: code, dates, machines."""
    known = p.runs - p.without_info
    lines = []
    if p.commits:
        parts = []
        for (commit, dirty), n in sorted(p.commits.items(), key=lambda kv: (-kv[1], str(kv[0]))):
            name = f"`{commit}`" if commit else "unknown (no git)"
            parts.append(name + (" **dirty** (uncommitted changes)" if dirty else "") + f" ({_count(n, known)})")
        lines.append(f"- **Code**: commit {'; '.join(parts)}")
    if p.first is not None:
        span = _time(p.first) if p.first == p.last else f"{_time(p.first)} – {_time(p.last)}"
        extra = f", {p.resumes} of them resumes" if p.resumes else ""
        lines.append(f"- **Runs started**: {span} ({p.sessions} sessions{extra})")
    for (host, cpu, cores, usable, plat), n in sorted(p.machines.items(), key=lambda kv: (-kv[1], str(kv[0]))):
        ncores = (f"{cores} cores" + (f" ({usable} usable)" if usable and usable != cores else "")) if cores else None
        what = ", ".join(x for x in (cpu, ncores, plat) if x) or "no machine recorded"
        lines.append(f"- **Machine**: `{host or 'unknown host'}`: {what} ({_count(n, known)})")
    if p.threads:
        lines.append("- **Torch threads**: " + "; ".join(f"{t} ({_count(n, known)})" for t, n in p.threads.items()))
    if p.software:
        lines.append("- **Software**: " + "; ".join(f"{s} ({_count(n, known)})" for s, n in p.software.items()))
    if p.without_info:
        lines.append(f"- {p.without_info} of {p.runs} runs have no run_info.json: their code and machine are unknown")
    if report_commit is not None or now is not None:
        when = _time(now) if now else None
        code = None
        if report_commit and report_commit.get("commit"):
            code = f"commit `{report_commit['commit']}`" + (" (dirty)" if report_commit.get("dirty") else "")
        lines.append("- **Report**: written " + " by dcomm-report at ".join(x for x in (when, code) if x))
    return lines
