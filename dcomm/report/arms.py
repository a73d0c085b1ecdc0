"""Group runs into arms (their overrides minus ``seed``) and label each arm from what it ran."""

from __future__ import annotations

import copy
import json
import math
from dataclasses import dataclass
from typing import Any, Optional

import numpy as np

from dcomm.report.collect import Run, override_key
from dcomm.report.stats import Summary, mean_ci

CHANNEL_ORDER = ("real", "discrete", "bernoulli", "gumbel", "none")


@dataclass(frozen=True)
class Descriptor:
    """What a run trained, from ``metrics.json`` (or ``.hydra/config.yaml`` for an unfinished run)."""

    task: Optional[str]
    channel: Optional[str]
    levels: Optional[int]
    lam: Optional[float]
    hidden: Optional[int]  # Cora: features per head
    norm: Optional[bool]
    message_size: Optional[int]  # gridnav: message elements
    bits: Optional[int]  # bernoulli: bits per message


def describe(run: Run) -> Descriptor:
    m, c = run.metrics or {}, run.config or {}
    mcfg = m.get("config") or {}
    model = mcfg.get("model") or c.get("model") or {}
    chan = mcfg.get("channel") or c.get("channel") or {}

    def pick(key: str, *fallbacks: Any) -> Any:
        if key in m and m[key] is not None:
            return m[key]
        return next((f for f in fallbacks if f is not None), None)

    levels = pick("levels", chan.get("levels"))
    lam = pick("lam", (c.get("loss") or {}).get("lam"))
    return Descriptor(task=pick("task", (c.get("task") or {}).get("name")), channel=pick("channel", chan.get("name")),
                      levels=int(levels) if levels is not None else None,
                      lam=float(lam) if lam is not None else None, hidden=model.get("hidden"), norm=model.get("norm"),
                      message_size=pick("message_size", model.get("message_size")), bits=chan.get("bits"))


def base_label(d: Descriptor, show_lam: bool) -> str:
    """A short human name; the caller disambiguates arms that share one."""
    ch = d.channel or "?"
    if d.task == "gridnav":
        name = {"real": f"real, {d.message_size} floats", "discrete": f"M={d.levels}, length {d.message_size}",
                "bernoulli": f"RCL, {d.bits} bits", "gumbel": f"Gumbel M={d.levels}, length {d.message_size}",
                "none": "none"}.get(ch, ch)
    else:
        name = {"real": f"real ({d.hidden}/head)", "discrete": f"discrete M={d.levels}",
                "gumbel": f"gumbel M={d.levels}", "none": "none"}.get(ch, ch)
    if show_lam and ch not in ("real", "none") and d.lam is not None:
        name += f" λ={d.lam:g}"
    return name


@dataclass
class Arm:
    """Runs that differ only in their seed."""

    key: tuple[str, ...]
    desc: Descriptor
    runs: list[Run]
    overrides: tuple[str, ...]  # the shared overrides (without seed); () when the runs have no .hydra/
    label: str = ""

    @property
    def finished(self) -> list[Run]:
        return sorted((r for r in self.runs if r.status == "finished"), key=lambda r: (r.seed is None, r.seed))

    @property
    def unfinished(self) -> list[Run]:
        return [r for r in self.runs if r.status != "finished"]

    def values(self, key: str) -> list[Optional[float]]:
        """``metrics[key]`` of each finished run (in seed order)."""
        out = []
        for r in self.finished:
            v = r.metrics.get(key)
            out.append(float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else None)
        return out

    def summary(self, key: str) -> Summary:
        return mean_ci([v for v in self.values(key) if v is not None])

    def series(self, column: str, x: str) -> list[tuple[np.ndarray, np.ndarray]]:
        """``(x, column)`` of every run's train.csv that has both (unfinished runs included)."""
        return [(r.curve[x], r.curve[column]) for r in self.runs if x in r.curve and column in r.curve]


# Config paths that do not make a different experiment: an arm's series is its config without them.
NOT_SERIES = (("seed",), ("data",), ("objectives",), ("resume",), ("progress",), ("logger",), ("loss", "lam"),
              ("train", "threads"), ("train", "log_every"), ("train", "checkpoint_every"))


def series_key(arm: Arm) -> str:
    """The arm's config without its penalty weight (and seed, data paths, threads): the arms of one
    curve of Table 3 / Fig. 6. Runs without ``.hydra/`` use their descriptor and metrics' config."""
    cfg = next((r.config for r in arm.runs if r.config), None)
    if cfg is None:
        mcfg = next((r.metrics.get("config") for r in arm.runs if r.metrics), None)
        cfg = {"descriptor": {k: v for k, v in arm.desc.__dict__.items() if k != "lam"}, **(mcfg or {})}
    cfg = copy.deepcopy(cfg)
    for path in NOT_SERIES:
        node = cfg
        for part in path[:-1]:
            node = node.get(part) if isinstance(node, dict) else None
        if isinstance(node, dict):
            node.pop(path[-1], None)
    return json.dumps(cfg, sort_keys=True, default=str)


def _sort_key(arm: Arm) -> tuple:
    d = arm.desc
    ch = CHANNEL_ORDER.index(d.channel) if d.channel in CHANNEL_ORDER else len(CHANNEL_ORDER)
    return (d.task or "", ch, -(d.hidden or 0) if d.channel == "real" else 0, -(d.levels or 0),
            -(d.message_size or 0), d.bits or 0, bool(d.norm), d.lam if d.lam is not None else math.inf, arm.key)


def group(runs: list[Run]) -> list[Arm]:
    """Arms keyed by (task, overrides minus seed); runs without ``.hydra/`` are keyed by their descriptor."""
    arms: dict[tuple[str, ...], Arm] = {}
    for run in runs:
        d = describe(run)
        if run.overrides is not None:
            shared = tuple(sorted(o for o in run.overrides if override_key(o) != "seed"))
            key = (str(d.task), "overrides", *shared)
        else:
            shared = ()
            key = (str(d.task), "descriptor", json.dumps(d.__dict__, sort_keys=True))
        if key not in arms:
            arms[key] = Arm(key=key, desc=d, runs=[], overrides=shared)
        arms[key].runs.append(run)
    out = sorted((part for arm in arms.values() for part in _split_repeats(arm)), key=_sort_key)
    _label(out)
    return out


def _where(run: Run) -> str:
    root = run.sweep_root or run.path.parent
    return "/".join(root.parts[-2:])


def _split_repeats(arm: Arm) -> list[Arm]:
    """An arm that holds one seed twice (the same overrides in two sweeps) is one arm per sweep:
    repeated seeds are not independent samples."""
    seeds = [r.seed for r in arm.runs]
    if len(seeds) == len(set(seeds)):
        return [arm]
    parts: dict[str, list[Run]] = {}
    for r in arm.runs:
        parts.setdefault(_where(r), []).append(r)
    return [Arm(key=(*arm.key, where), desc=arm.desc, runs=runs, overrides=arm.overrides)
            for where, runs in parts.items()]


def _label(arms: list[Arm]) -> None:
    lams = {}
    for a in arms:
        lams.setdefault(a.desc.task, set()).add(a.desc.lam)
    for a in arms:
        a.label = base_label(a.desc, show_lam=len(lams[a.desc.task]) > 1)
    tags = (lambda a, same: [o for o in a.overrides if not all(o in b.overrides for b in same)],
            lambda a, same: [_where(a.runs[0])], lambda a, same: [a.runs[0].path.name])
    for tag in tags:  # add what tells colliding arms apart: their overrides, then sweep, then directory
        by_label: dict[str, list[Arm]] = {}
        for a in arms:
            by_label.setdefault(a.label, []).append(a)
        for same in (s for s in by_label.values() if len(s) > 1):
            extra = {id(a): tag(a, same) for a in same}
            for a in same:
                if extra[id(a)]:
                    a.label += f" ({', '.join(extra[id(a)])})"
