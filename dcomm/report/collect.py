"""Find the runs and sweeps below a path and read what each left on disk.

A *run* is a directory holding ``metrics.json``, ``train.csv`` or ``.hydra/overrides.yaml``. A
*sweep* is the directory a Hydra multirun wrote into: the basic sweeper saves ``multirun.yaml``
there before launching; the Optuna sweeper does not, so its settings are read from a run's
``.hydra/hydra.yaml`` (``hydra.sweeper``) and its result from ``optimization_results.yaml``.

What a run computed is its *effective config*: ``{group: {key: value}}`` for the config groups it
used, without the keys that do not change results. A finished run states it in ``metrics.json``
(``config``, written with ``channel_label``); an unfinished one is reduced here from
``.hydra/config.yaml`` by :func:`dcomm.config.effective_config`.
"""

from __future__ import annotations

import csv
import json
import logging
import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, Mapping, Optional

import numpy as np
import yaml

log = logging.getLogger(__name__)
RunStatus = Literal["finished", "unfinished", "empty"]
SKIP_DIRS = {".hydra", "report", "__pycache__", "superseded", "logs"}
ConfigSource = Literal["metrics", "hydra", "metrics (old format)", "descriptor"]


class ReportError(Exception):
    """A path or input the report cannot use; reported as one line, exit code 2."""


def _yaml(path: Path) -> Any:
    try:
        with open(path) as f:
            return yaml.safe_load(f)
    except (OSError, yaml.YAMLError) as exc:
        log.warning("%s: unreadable (%s); ignored", path, str(exc).splitlines()[0])
        return None


def effective_config(config: Mapping[str, Any]) -> dict[str, Any]:
    """What changes a run's results, from its composed config (``.hydra/config.yaml``), as plain JSON
    values: :func:`dcomm.config.effective_config`, the reduction the runner writes into metrics.json."""
    from dcomm.config import effective_config as reduce

    return json.loads(json.dumps(reduce(dict(config)), default=str))


def override_key(override: str) -> str:
    """``'+model.hidden=8'`` -> ``'model.hidden'``."""
    return override.split("=", 1)[0].lstrip("+~")


QUOTES = "'\""


def _is_path(value: str) -> bool:
    v = value.strip(QUOTES)
    return v.startswith(("/", "~", "\\")) or (len(v) > 2 and v[1] == ":" and v[2] in "/\\")


def public_value(value: Any) -> Any:
    """A string that is an absolute path as ``<its last part>``; anything else as it is."""
    if isinstance(value, str) and _is_path(value):
        return f"<{Path(value.strip(QUOTES)).name}>"
    return value


def public_overrides(overrides: Optional[list[str]]) -> list[str]:
    """Overrides as a report shows them: without ``data.*`` and ``hydra.*`` (where a run ran, not what it
    computed) and with any other absolute path cut to its last part, so no page names the machine's paths."""
    out = []
    for o in overrides or []:
        key = override_key(o)
        if key.split(".", 1)[0] in ("data", "hydra"):
            continue
        k, sep, v = o.partition("=")
        out.append(f"{k}={public_value(v)}" if sep else o)
    return out


def read_curve(path: Path) -> dict[str, np.ndarray]:
    """``train.csv`` as float columns; empty cells become NaN, a torn last row is dropped."""
    try:
        with open(path, newline="") as f:
            rows = list(csv.reader(f))
    except OSError:
        return {}
    if not rows:
        return {}
    header, body = rows[0], rows[1:]
    good = []
    for row in body:
        if len(row) != len(header):
            continue
        try:
            good.append([float(v) if v not in ("", "None") else math.nan for v in row])
        except ValueError:
            continue
    data = np.array(good, dtype=float).reshape(len(good), len(header))
    return {name: data[:, i] for i, name in enumerate(header)}


@dataclass
class Run:
    """One job's directory and what it holds."""

    path: Path
    status: RunStatus
    metrics: Optional[dict[str, Any]]
    config: Optional[dict[str, Any]]  # .hydra/config.yaml (the composed config)
    overrides: Optional[list[str]]
    curve: dict[str, np.ndarray]
    job_num: Optional[int] = None
    hydra: Optional[dict[str, Any]] = None
    sweep_root: Optional[Path] = None
    last_write: Optional[float] = None
    info: Optional[dict[str, Any]] = None  # run_info.json
    effective: dict[str, Any] = field(default_factory=dict)  # {group: {key: value}}
    config_source: ConfigSource = "descriptor"

    @property
    def config_known(self) -> bool:
        """Whether :attr:`effective` is the run's whole effective config (not pieced from metrics)."""
        return self.config_source in ("metrics", "hydra")

    @property
    def task(self) -> Optional[str]:
        m = self.metrics or {}
        name = m.get("task") or (self.effective.get("task") or {}).get("name")
        return str(name) if name is not None else None

    @property
    def channel(self) -> Optional[str]:
        m = self.metrics or {}
        name = m.get("channel") or (self.effective.get("channel") or {}).get("name")
        return str(name) if name is not None else None

    @property
    def channel_label(self) -> str:
        """The channel's own short name (``metrics.json`` ``channel_label``), else its config name."""
        label = (self.metrics or {}).get("channel_label")
        return str(label) if label else (self.channel or "?")

    @property
    def seed(self) -> Optional[int]:
        if self.metrics and "seed" in self.metrics:
            return int(self.metrics["seed"])
        if self.config and "seed" in self.config:
            return int(self.config["seed"])
        return None

    @property
    def rows(self) -> int:
        return len(next(iter(self.curve.values()))) if self.curve else 0


def _json(path: Path, unreadable: str) -> Any:
    """``path``'s JSON, or None when it is missing or unreadable (warned: ``unreadable`` says what follows)."""
    if not path.is_file():
        return None
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        log.warning("%s: unreadable %s (%s); %s", path.parent, path.name, exc, unreadable)
        return None


def load_run(path: Path) -> Run:
    """Read one run directory (any of its files may be missing)."""
    metrics = _json(path / "metrics.json", "treated as unfinished")
    hydra_dir = path / ".hydra"
    config = _yaml(hydra_dir / "config.yaml") if (hydra_dir / "config.yaml").is_file() else None
    overrides = _yaml(hydra_dir / "overrides.yaml") if (hydra_dir / "overrides.yaml").is_file() else None
    hydra_cfg = _yaml(hydra_dir / "hydra.yaml") if (hydra_dir / "hydra.yaml").is_file() else None
    hydra_cfg = (hydra_cfg or {}).get("hydra") if isinstance(hydra_cfg, dict) else None
    csv_path = path / "train.csv"
    curve = read_curve(csv_path) if csv_path.is_file() else {}
    status: RunStatus = "finished" if metrics is not None else ("unfinished" if curve else "empty")
    info = _json(path / "run_info.json", "ignored")
    run = Run(path=path, status=status, metrics=metrics, config=config if isinstance(config, dict) else None,
              overrides=[str(o) for o in overrides] if isinstance(overrides, list) else None, curve=curve,
              hydra=hydra_cfg, last_write=csv_path.stat().st_mtime if csv_path.is_file() else None,
              info=info if isinstance(info, dict) else None)
    run.effective, run.config_source = _effective(run)
    job = (hydra_cfg or {}).get("job") or {}
    if isinstance(job.get("num"), int):
        run.job_num = job["num"]
    run.sweep_root = _sweep_root(run)
    return run


def _effective(run: Run) -> tuple[dict[str, Any], ConfigSource]:
    """The run's effective config and where it came from (see the module docstring)."""
    m = run.metrics or {}
    mcfg = m.get("config")
    if isinstance(mcfg, dict) and "channel_label" in m:  # reduced again: keys added since drop at their defaults
        return effective_config(mcfg), "metrics"
    if run.config is not None:
        return effective_config(run.config), "hydra"
    if isinstance(mcfg, dict) and mcfg:  # an older metrics.json: some groups, not reduced
        cfg = {k: dict(v) for k, v in mcfg.items() if isinstance(v, dict)}
        for group, key in (("task", "task"), ("channel", "channel")):
            if m.get(key) is not None:
                cfg.setdefault(group, {}).setdefault("name", m[key])
        if m.get("levels") is not None:
            cfg.setdefault("channel", {}).setdefault("levels", m["levels"])
        if m.get("lam") is not None:
            cfg.setdefault("loss", {}).setdefault("lam", m["lam"])
        return effective_config(cfg), "metrics (old format)"
    cfg: dict[str, Any] = {}
    for group, key, leaf in (("task", "task", "name"), ("channel", "channel", "name"),
                             ("channel", "levels", "levels"), ("loss", "lam", "lam")):
        if m.get(key) is not None:
            cfg.setdefault(group, {})[leaf] = m[key]
    return cfg, "descriptor"


def _sweep_root(run: Run) -> Optional[Path]:
    """The on-disk sweep directory of a multirun job (robust to the sweep having been moved)."""
    h = run.hydra or {}
    if h.get("mode") != "MULTIRUN":
        return None
    runtime, sweep = h.get("runtime") or {}, h.get("sweep") or {}
    out, cwd, sdir = runtime.get("output_dir"), runtime.get("cwd") or "", sweep.get("dir")
    if isinstance(out, str) and isinstance(sdir, str):
        rel = os.path.relpath(out, os.path.join(cwd, sdir))
        parts = Path(rel).parts
        if parts and ".." not in parts and len(parts) <= len(run.path.parts):
            return run.path.parents[len(parts) - 1]
    return run.path.parent


@dataclass
class Sweep:
    """A multirun: its sweeper, the jobs it was to launch, and the runs found."""

    path: Path
    sweeper: str
    runs: list[Run] = field(default_factory=list)
    expected: Optional[list[list[str]]] = None  # basic sweeper: each job's overrides, in job order
    n_trials: Optional[int] = None  # optuna
    directions: list[str] = field(default_factory=list)
    objectives: Optional[list[str]] = None
    results: Optional[dict[str, Any]] = None  # optimization_results.yaml

    def never_started(self) -> list[str]:
        """One line per expected job that has no directory."""
        if self.expected is not None:
            have = {frozenset(r.overrides) for r in self.runs if r.overrides is not None}
            return [f"#{i}: {' '.join(public_overrides(o))}" for i, o in enumerate(self.expected)
                    if frozenset(o) not in have]
        if self.n_trials is not None:
            nums = {r.job_num for r in self.runs}
            return [f"trial #{i}" for i in range(self.n_trials) if i not in nums]
        return []

    @property
    def n_expected(self) -> Optional[int]:
        return len(self.expected) if self.expected is not None else self.n_trials


def expand_basic(params: Optional[dict[str, Any]], task_overrides: list[str]) -> list[list[str]]:
    """The basic sweeper's job list, in job order (``dcomm.sweeps.job_list`` without arms)."""
    from dcomm.sweeps import job_list

    return job_list(params, None, task_overrides)


def expand_dcomm(params: Optional[dict[str, Any]], arms: Optional[list[str]], task_overrides: list[str]
                 ) -> list[list[str]]:
    """The dcomm sweeper's job list (``hydra/sweeper=dcomm``: arm lines crossed with the params), in job order."""
    from dcomm.sweeps import job_list

    return job_list(params, arms, [o for o in task_overrides if not override_key(o).startswith("hydra.")])


def _sweep_from(path: Path, hydra_cfg: dict[str, Any], top: dict[str, Any], from_multirun: bool) -> Sweep:
    sweeper_cfg = hydra_cfg.get("sweeper") or {}
    target = str(sweeper_cfg.get("_target_", "unknown"))
    kind = "basic" if target.endswith("BasicSweeper") else (
        "optuna" if "optuna" in target.lower() else ("dcomm" if target.endswith("DcommSweeper")
                                                      else target.rsplit(".", 1)[-1]))
    sweep = Sweep(path=path, sweeper=kind)
    if kind in ("basic", "dcomm") and from_multirun:
        task = list((hydra_cfg.get("overrides") or {}).get("task") or [])
        try:
            sweep.expected = (expand_basic(sweeper_cfg.get("params"), task) if kind == "basic" else
                              expand_dcomm(sweeper_cfg.get("params"), sweeper_cfg.get("arms"), task))
        except Exception as exc:  # a sweep string this Hydra cannot parse: say so, keep going
            log.warning("%s: cannot expand the sweep's job list (%s)", path,
                        str(exc).splitlines()[0] if str(exc) else type(exc).__name__)
    elif kind == "optuna":
        sweep.n_trials = sweeper_cfg.get("n_trials")
        direction = sweeper_cfg.get("direction")
        sweep.directions = [str(d) for d in (direction if isinstance(direction, list) else [direction])]
        if (path / "optimization_results.yaml").is_file():
            sweep.results = _yaml(path / "optimization_results.yaml")
    objectives = top.get("objectives")
    sweep.objectives = [str(o) for o in objectives] if isinstance(objectives, list) else None
    return sweep


@dataclass
class Collection:
    """Everything found below one path."""

    root: Path
    runs: list[Run]
    sweeps: list[Sweep]
    single: bool  # the path is itself a run directory

    @property
    def finished(self) -> list[Run]:
        return [r for r in self.runs if r.status == "finished"]


def _is_run_dir(path: Path, files: set[str]) -> bool:
    return "metrics.json" in files or "train.csv" in files or (path / ".hydra" / "overrides.yaml").is_file()


def collect(path: Path) -> Collection:
    """Read every run and sweep below ``path`` (or the single run ``path`` is)."""
    path = Path(path)
    if not path.exists():
        raise ReportError(f"{path}: no such directory")
    if not path.is_dir():
        raise ReportError(f"{path}: not a directory (give a sweep or run directory)")
    run_dirs: list[Path] = []
    multiruns: list[Path] = []
    single = _is_run_dir(path, {p.name for p in path.iterdir() if p.is_file()})
    if single:
        run_dirs = [path]
    else:
        for dirpath, dirnames, filenames in os.walk(path):
            here, files = Path(dirpath), set(filenames)
            dirnames[:] = sorted(d for d in dirnames if d not in SKIP_DIRS)
            if "multirun.yaml" in files:
                multiruns.append(here)
            if _is_run_dir(here, files):
                run_dirs.append(here)
                dirnames[:] = []  # a run holds no runs
    runs = [load_run(p) for p in run_dirs]
    sweeps: dict[Path, Sweep] = {}
    for mpath in multiruns:
        top = _yaml(mpath / "multirun.yaml")
        if isinstance(top, dict):
            sweeps[mpath] = _sweep_from(mpath, top.get("hydra") or {}, top, from_multirun=True)
    if not runs:
        waiting = sum(s.n_expected or 0 for s in sweeps.values())
        hint = f" (a sweep of {waiting} jobs, none started yet)" if waiting else ""
        raise ReportError(f"{path}: no runs found (no metrics.json, train.csv or .hydra/overrides.yaml below it)"
                          f"{hint}")
    if not single:
        for run in runs:
            root = run.sweep_root
            if root is None:
                continue
            if root not in sweeps:
                sweeps[root] = _sweep_from(root, run.hydra or {}, run.config or {}, from_multirun=False)
            sweeps[root].runs.append(run)
    log.info("found %d runs (%d finished) in %d sweeps below %s", len(runs),
             sum(r.status == "finished" for r in runs), len(sweeps), path)
    return Collection(root=path, runs=runs, sweeps=sorted(sweeps.values(), key=lambda s: str(s.path)), single=single)


def age(run: Run) -> Optional[float]:
    """Seconds since ``train.csv`` was last written."""
    return None if run.last_write is None else max(0.0, time.time() - run.last_write)
