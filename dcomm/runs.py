"""Run directories: what a run records about itself, and whether a launch skips, resumes or starts it.

The rule (``resume`` is a top-level key, excluded from Hydra's ``override_dirname``):

* multirun (``-m``, the presets): each job's directory is fixed by its number and overrides. A job
  whose ``metrics.json`` exists is **skipped** and one with a ``checkpoint.pt`` is **resumed**, as
  long as the config stored in its ``run_info.json`` equals the current one (keys in
  :data:`IGNORED` aside); otherwise it is rerun and the log line says which keys differ.
  ``resume=false`` reruns every job.
* single run: fresh by default. ``resume=true`` continues the newest run of the same overrides
  that has a checkpoint and no ``metrics.json``: the run directory itself when it is fixed
  (``hydra.run.dir=...``), else the newest match under the static part of ``hydra.run.dir``
  (``outputs/runs``); the new empty timestamped directory is removed. None: a one-line error.

Whatever a rerun would overwrite is moved to ``<run>/superseded/<time>/`` first, never deleted.
"""

from __future__ import annotations

import datetime as _dt
import importlib.metadata as metadata
import json
import logging
import os
import platform
import shutil
import socket
import subprocess
import sys
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Any, Literal, Mapping, Optional

from dcomm.checkpoint import CHECKPOINT
from dcomm.io import write_json
from dcomm.tracking import TELEMETRY_OFF

log = logging.getLogger(__name__)
RUN_INFO = "run_info.json"
METRICS = "metrics.json"
REPO_ROOT = Path(__file__).resolve().parents[1]
# Keys that do not change what a run computes: they may differ between a run and its resume or skip.
IGNORED = ("resume", "progress", "logger", "objectives", "train.checkpoint_every", "train.log_every",
           "data.root", "data.seed_dir", "data.verify")
ARTIFACTS = ("train.csv", METRICS, CHECKPOINT, RUN_INFO, "logs")
RECORDED_ENV = (*TELEMETRY_OFF, "WANDB_MODE", "CUDA_VISIBLE_DEVICES", "OMP_NUM_THREADS")  # in each session
Action = Literal["fresh", "resume", "skip"]


class ResumeError(ValueError):
    """``resume=true`` but nothing to continue (one line, exit code 2)."""


@dataclass
class Plan:
    """What a launch does with one job: ``run_dir`` is where it runs (or already finished)."""

    action: Action
    run_dir: Path
    reason: str


def git_state(repo: Path = REPO_ROOT) -> dict[str, Any]:
    """``{"commit", "dirty"}`` of the repository dcomm runs from (None where git or the repo is missing)."""

    def git(*args: str) -> Optional[str]:
        try:
            out = subprocess.run(["git", "-C", str(repo), *args], capture_output=True, text=True, timeout=10)
        except (OSError, subprocess.TimeoutExpired):
            return None
        return out.stdout if out.returncode == 0 else None

    commit = git("rev-parse", "HEAD")
    status = git("status", "--porcelain") if commit else None
    return {"commit": commit.strip() if commit else None, "dirty": bool(status.strip()) if status is not None else None}


def package_versions() -> dict[str, str]:
    """Every installed distribution's version, by name (sorted); read once per process (a sweep's jobs
    in one process would each read every distribution's metadata again, a tenth of a second or more)."""
    return dict(_package_versions())


@cache
def _package_versions() -> tuple[tuple[str, str], ...]:
    out = {}
    for dist in metadata.distributions():
        name = dist.metadata.get("Name")
        if name:
            out[name] = dist.version
    return tuple(sorted(out.items(), key=lambda kv: kv[0].lower()))


def identity(config: Mapping[str, Any]) -> dict[str, Any]:
    """``config`` without the :data:`IGNORED` keys (dotted paths) and without the keys a group's config
    names as changing nothing at its values (:func:`dcomm.config.irrelevant_keys`): a key added with a
    default that changes nothing leaves earlier runs the same config."""
    from dcomm.config import irrelevant_keys

    out = json.loads(json.dumps(config, default=str))
    for key in IGNORED:
        *path, leaf = key.split(".")
        node = out
        for part in path:
            node = node.get(part) if isinstance(node, dict) else None
        if isinstance(node, dict):
            node.pop(leaf, None)
    for group, values in out.items():
        if isinstance(values, dict):
            for key in irrelevant_keys(group, values):
                values.pop(key, None)
    return out


def config_diff(a: Any, b: Any, prefix: str = "") -> list[str]:
    """Dotted keys whose values differ between two nested configs (sorted)."""
    if isinstance(a, Mapping) and isinstance(b, Mapping):
        keys = sorted(set(a) | set(b))
        return [d for k in keys for d in config_diff(a.get(k, "<absent>"), b.get(k, "<absent>"), f"{prefix}{k}.")]
    return [] if a == b else [prefix[:-1] or "<root>"]


def read_info(run_dir: Path) -> Optional[dict[str, Any]]:
    path = Path(run_dir) / RUN_INFO
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def machine() -> dict[str, Any]:
    """The machine a session runs on: CPU model, logical cores (and those this process may use),
    platform, and torch's thread count at this point (before a task applies ``train.threads``)."""
    cpu = None
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next((line.split(":", 1)[1].strip() for line in f if line.lower().startswith("model name")), None)
    except OSError:
        pass
    out: dict[str, Any] = {"cpu": cpu or platform.processor() or platform.machine() or None,
                           "cores": os.cpu_count(), "platform": platform.platform()}
    if hasattr(os, "sched_getaffinity"):
        out["usable_cores"] = len(os.sched_getaffinity(0))
    torch = sys.modules.get("torch")  # only if a task imported it already: never import torch for this
    if torch is not None and hasattr(torch, "get_num_threads"):
        out["torch_threads"] = torch.get_num_threads()
    return out


def _now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")


def record(run_dir: Path, config: Mapping[str, Any], *, overrides: list[str], override_dirname: str,
           group: Optional[str], job: Mapping[str, Any], resumed: bool) -> dict[str, Any]:
    """Write (fresh) or extend (resume: one more session) ``run_info.json``; returns its content."""
    git = git_state()
    session = {"started": _now(), "resumed": resumed, "git": git, "host": socket.gethostname(),
               "machine": machine(), "argv": sys.argv[1:],
               "env": {k: os.environ[k] for k in RECORDED_ENV if k in os.environ}}
    old = read_info(run_dir) if resumed else None
    if old is not None:
        if old.get("git", {}).get("commit") != git["commit"] or git["dirty"]:
            log.warning("resuming %s with code at %s%s (the run started at %s): results may not match an "
                        "uninterrupted run", run_dir, git["commit"], " (dirty)" if git["dirty"] else "",
                        old.get("git", {}).get("commit"))
        info = {**old, "sessions": [*old.get("sessions", []), session]}
    else:
        info = {"config": dict(config), "overrides": list(overrides), "override_dirname": override_dirname,
                "group": group, "job": dict(job), "run_dir": str(Path(run_dir).resolve()), "git": git,
                "python": platform.python_version(), "packages": package_versions(), "sessions": [session]}
    write_json(Path(run_dir) / RUN_INFO, info)
    return info


def supersede(run_dir: Path, reason: str) -> Optional[Path]:
    """Move the artifacts of an earlier run out of the way (``superseded/<time>/``); returns it."""
    run_dir = Path(run_dir)
    present = [run_dir / name for name in ARTIFACTS if (run_dir / name).exists()]
    if not present:
        return None
    dest = run_dir / "superseded" / _dt.datetime.now().strftime("%Y%m%d-%H%M%S-%f")
    dest.mkdir(parents=True)
    for path in present:
        shutil.move(str(path), dest / path.name)
    (dest / "reason.txt").write_text(reason + "\n")
    log.info("moved the earlier run's files of %s to %s (%s)", run_dir, dest, reason)
    return dest


def _compare(run_dir: Path, config: Mapping[str, Any]) -> Optional[str]:
    """Why ``run_dir``'s stored run is not the same config, or None when it is."""
    info = read_info(run_dir)
    if info is None or "config" not in info:
        return f"no readable {RUN_INFO} in {run_dir}: its config is unknown"
    diff = config_diff(identity(info["config"]), identity(config))
    if diff:
        more = f" (+{len(diff) - 6} more)" if len(diff) > 6 else ""
        return f"config differs from the stored run in {', '.join(diff[:6])}{more}"
    return None


def _in_place(run_dir: Path, config: Mapping[str, Any]) -> Optional[Plan]:
    """Skip (finished) or resume (checkpoint) ``run_dir`` if it holds the same config; None if not."""
    finished, ckpt = (run_dir / METRICS).is_file(), (run_dir / CHECKPOINT).is_file()
    if not (finished or ckpt):
        return None
    why = _compare(run_dir, config)
    if why is not None:
        return Plan("fresh", run_dir, why)
    if finished:
        return Plan("skip", run_dir, f"{run_dir} already finished with the same config")
    return Plan("resume", run_dir, f"{run_dir} has a checkpoint of the same config")


def search_root(run_dir_pattern: str) -> tuple[Optional[Path], int]:
    """Static prefix of an unresolved ``hydra.run.dir`` and how many levels below it runs live."""
    parts = Path(run_dir_pattern).parts
    dynamic = [i for i, p in enumerate(parts) if "${" in p]
    if not dynamic:
        return None, 0
    return Path(*parts[: dynamic[0]]) if dynamic[0] else Path("."), len(parts) - dynamic[0]


def find_resumable(root: Path, depth: int, config: Mapping[str, Any], override_dirname: str,
                   exclude: Path) -> tuple[Optional[Path], list[str]]:
    """Newest dir ``depth`` levels under ``root`` with a checkpoint, no metrics and this run's
    overrides and config; also the reasons other same-override candidates were passed over."""
    best, passed = None, []
    for ckpt in root.glob("/".join(["*"] * depth) + f"/{CHECKPOINT}"):
        cand = ckpt.parent
        if cand.resolve() == exclude.resolve() or (cand / METRICS).exists():
            continue
        info = read_info(cand)
        if info is None or info.get("override_dirname") != override_dirname:
            continue
        why = _compare(cand, config)
        if why is not None:
            passed.append(f"{cand}: {why}")
        elif best is None or ckpt.stat().st_mtime > (best / CHECKPOINT).stat().st_mtime:
            best = cand
    return best, passed


def plan_run(out_dir: Path, config: Mapping[str, Any], *, multirun: bool, resume: Optional[bool],
             override_dirname: str, run_dir_pattern: str) -> Plan:
    """Decide what this job does (see the module docstring); raises :class:`ResumeError`."""
    out_dir = Path(out_dir)
    if resume is False or (not multirun and resume is None):
        return Plan("fresh", out_dir, "resume=false" if resume is False else "a new run")
    here = _in_place(out_dir, config)
    if multirun:
        return here or Plan("fresh", out_dir, "nothing to skip or resume here")
    if here is not None and here.action != "fresh":
        return here
    root, depth = search_root(run_dir_pattern)
    found, passed = find_resumable(root, depth, config, override_dirname, out_dir) if root else (None, [])
    if found is not None:
        return Plan("resume", found, f"newest interrupted run of overrides '{override_dirname}'")
    where = f"under {root}" if root else f"in {out_dir} (a fixed hydra.run.dir)"
    detail = f"; passed over: {passed[0]}" + (f" (+{len(passed) - 1} more)" if len(passed) > 1 else "") if passed else ""
    if here is not None:  # the fixed run dir holds a run of another config
        detail = f"; {out_dir}: {here.reason}"
    raise ResumeError(f"resume=true: no interrupted run to continue {where} (a run dir with {CHECKPOINT}, "
                      f"no {METRICS}, overrides '{override_dirname}' and the same config){detail}")


def move_file_logs(old: Path, new: Path) -> None:
    """Point logging file handlers writing into ``old`` at the same file names in ``new`` (append)."""
    loggers = [logging.getLogger(), *[logging.getLogger(n) for n in logging.root.manager.loggerDict]]
    for logger in loggers:
        for handler in getattr(logger, "handlers", []):
            if isinstance(handler, logging.FileHandler) and Path(handler.baseFilename).parent == Path(old).resolve():
                handler.acquire()
                try:
                    handler.close()
                    handler.baseFilename = str(Path(new).resolve() / Path(handler.baseFilename).name)
                    handler.mode = "a"  # FileHandler.emit reopens a closed non-"w" handler
                finally:
                    handler.release()


def sweep_group(sweep_dir: str) -> str:
    """A wandb group name for a sweep directory: its name, prefixed by its parent's for bare times."""
    path = Path(sweep_dir)
    name = path.name
    if name[:1].isdigit() and all(c.isdigit() or c in "-_:." for c in name) and path.parent.name:
        return f"{path.parent.name}_{name}"
    return name




@dataclass
class Job:
    """A planned job: ``info`` is its ``run_info.json`` content (None when skipped)."""

    action: Action
    run_dir: Path
    reason: str
    info: Optional[dict[str, Any]]


def start_job(cfg: Any, out_dir: Path) -> Job:
    """Inside Hydra's task function: plan the job, switch to the resumed run dir if another one,
    move earlier files aside for a fresh start, and write ``run_info.json``."""
    from hydra.core.hydra_config import HydraConfig
    from hydra.types import RunMode
    from omegaconf import OmegaConf

    hc = HydraConfig.get()
    multirun = hc.mode == RunMode.MULTIRUN
    config = OmegaConf.to_container(cfg, resolve=True)
    pattern = str(OmegaConf.to_container(hc.run, resolve=False)["dir"])
    name = hc.job.override_dirname
    plan = plan_run(out_dir, config, multirun=multirun, resume=cfg.get("resume"), override_dirname=name,
                    run_dir_pattern=pattern)
    if plan.action == "skip":
        log.info("skipping %s: %s", out_dir, plan.reason)
        return Job(plan.action, plan.run_dir, plan.reason, None)
    if Path(plan.run_dir).resolve() != Path(out_dir).resolve():
        move_file_logs(out_dir, plan.run_dir)
        shutil.rmtree(out_dir, ignore_errors=True)
        log.info("resume=true: continuing %s (%s); removed the new empty %s", plan.run_dir, plan.reason, out_dir)
    elif plan.action == "resume":
        log.info("resuming %s: %s", plan.run_dir, plan.reason)
    else:
        if (Path(out_dir) / METRICS).exists() or (Path(out_dir) / CHECKPOINT).exists():
            log.info("rerunning %s: %s", out_dir, plan.reason)
        supersede(plan.run_dir, plan.reason)
    job = {"name": hc.job.name, "mode": "MULTIRUN" if multirun else "RUN",
           "num": hc.job.num if multirun else None}
    info = record(plan.run_dir, config, overrides=list(hc.overrides.task), override_dirname=name,
                  group=sweep_group(str(hc.sweep.dir)) if multirun else None, job=job,
                  resumed=plan.action == "resume")
    return Job(plan.action, Path(plan.run_dir), plan.reason, info)


__all__ = ["IGNORED", "RUN_INFO", "Job", "Plan", "ResumeError", "config_diff", "find_resumable", "git_state",
           "identity", "machine", "move_file_logs", "package_versions", "plan_run", "read_info", "record",
           "search_root", "start_job", "supersede", "sweep_group"]
