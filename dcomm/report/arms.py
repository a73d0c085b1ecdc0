"""Group runs into arms (their effective config minus the seed) and label each arm by what tells it apart.

An arm's name is its preset's (made with ``arm=<name>``: ``conf/arm/<name>.yaml``) or else the channel's
own short name (``metrics.json`` ``channel_label``). Its label is that name then, among the arms of the
same task that share it, as few ``key=value`` of the effective config as tell them apart (``real
model.hidden=8`` / ``real model.hidden=1``; ``M=16 λ=0.1``); a preset's arm shows only what differs from
the preset (``wire_best loss.rate=0``). A label longer than :data:`MAX_LABEL` names its keys by their last
part, then, if still too long, is numbered (``M=4 #3``); arms.csv and arms.json keep every arm's whole
effective config. Runs of the same effective config and seed found twice (two sweeps) are one
computation: counted once.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from typing import Any, Iterable, Optional

import numpy as np

from dcomm.report.collect import Run, override_key, public_overrides, public_value
from dcomm.report.presets import GROUP as PRESET_GROUP
from dcomm.report.presets import preset
from dcomm.report.stats import Summary, mean_ci

# the known channels first, in this order (presentation only; other channels follow by name)
CHANNEL_ORDER = ("real", "discrete", "bernoulli", "gumbel", "none")
# the penalty weight and its schedule: an arm's *series* (one curve of thesis Table 3 / Fig. 6) is its
# effective config without them
LAM = "loss.lam"
SERIES_DROP = (LAM, "loss.delay", "loss.ramp")
# the order keys are chosen and written in a label: the penalty weight first, then the channel's keys,
# the model's, the environment's, the task's, the training schedule's
GROUP_RANK = {"channel": 1, "model": 2, "env": 3, "task": 4, "train": 5, "loss": 6}
MISSING = object()
MAX_LABEL = 40  # characters; a longer label names its keys by their last part, then is numbered


def flatten(cfg: Any, prefix: str = "") -> dict[str, Any]:
    """``{"model": {"hidden": 8}}`` -> ``{"model.hidden": 8}`` (lists are leaves)."""
    if not isinstance(cfg, dict):
        return {prefix[:-1]: cfg} if prefix else {}
    out: dict[str, Any] = {}
    for k, v in cfg.items():
        if isinstance(v, dict) and v:
            out.update(flatten(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def canonical(v: Any) -> Any:
    """A value as compared between runs: numbers as floats (``0`` == ``0.0``, ``1e-1`` == ``0.1``)."""
    if isinstance(v, bool) or v is None or isinstance(v, str):
        return v
    if isinstance(v, (int, float)):
        return float(v)
    if isinstance(v, dict):
        return {str(k): canonical(x) for k, x in sorted(v.items(), key=lambda kv: str(kv[0]))}
    if isinstance(v, (list, tuple)):
        return [canonical(x) for x in v]
    return str(v)


def config_key(cfg: dict[str, Any]) -> str:
    return json.dumps(canonical(cfg), sort_keys=True)


def _component(key: str) -> bool:
    """Whether ``key`` is a group's component name (``model.name``): what the group's option is."""
    return key.count(".") == 1 and key.endswith(".name")


def key_rank(key: str) -> tuple:
    """Where a dotted key goes in a label (and which of equally telling keys is chosen first): the penalty
    weight, then by group, a group's component name before its other keys."""
    if key == LAM:
        return (0, 0, key)
    return (GROUP_RANK.get(key.split(".", 1)[0], 7), 0 if _component(key) else 1, key)


def fmt_value(v: Any) -> str:
    if v is MISSING:
        return "–"
    if isinstance(v, bool):
        return "true" if v else "false"
    if v is None:
        return "null"
    if isinstance(v, float):
        return f"{v:g}"
    if isinstance(v, (list, dict)):
        return json.dumps(v, separators=(",", ":"))
    return str(public_value(v))


def fmt_part(key: str, v: Any) -> str:
    """``model.hidden=8``; the penalty weight as ``λ=0.1``; a component's name as its override (``model=gcn``)."""
    if _component(key):
        return f"{key.split('.', 1)[0]}={fmt_value(v)}"
    return f"{'λ' if key == LAM else key}={fmt_value(v)}"


@dataclass
class Arm:
    """Runs that differ only in their seed (one per seed: repeats of a computation are merged)."""

    key: str
    task: Optional[str]
    channel: Optional[str]
    channel_label: str
    config: dict[str, Any]  # the effective config, {group: {key: value}}
    runs: list[Run]
    duplicates: list[tuple[Run, Run]] = field(default_factory=list)  # (merged run, the run kept)
    label: str = ""
    parts: list[tuple[str, str]] = field(default_factory=list)  # (dotted key, "key=value") after the name
    name: str = ""  # the preset's name, or the channel label (the label's first word)
    preset_keys: list[str] = field(default_factory=list)  # the keys its preset sets (tables show them)

    @property
    def flat(self) -> dict[str, Any]:
        return flatten(self.config)

    def get(self, key: str, default: Any = None) -> Any:
        """A dotted key of the effective config (``"model.hidden"``)."""
        return self.flat.get(key, default)

    @property
    def lam(self) -> Optional[float]:
        v = self.get(LAM)
        return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else None

    @property
    def series_label(self) -> str:
        """The label without the penalty weight: the name of the arm's λ curve."""
        return " ".join([self.name or self.channel_label, *(text for key, text in self.parts if key != LAM)])

    @property
    def overrides(self) -> tuple[str, ...]:
        """The first run's Hydra overrides without the seed (for display: runs merged here may differ;
        no data paths, see :func:`public_overrides`)."""
        for r in self.runs:
            if r.overrides is not None:
                return tuple(o for o in public_overrides(r.overrides) if override_key(o) != "seed")
        return ()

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


UNKNOWN_TASK = "?"  # the task of arms whose runs do not say


def task_of(arm: Arm) -> str:
    """The arm's task name, :data:`UNKNOWN_TASK` where its runs do not say."""
    return arm.task or UNKNOWN_TASK


def of_task(arms: Iterable[Arm], task: str) -> list[Arm]:
    """The arms of ``task`` (:func:`task_of`), in their order."""
    return [a for a in arms if task_of(a) == task]


def series_key(arm: Arm) -> str:
    """The arm's effective config without the penalty weight and its schedule: the arms of one
    curve of Table 3 / Fig. 6."""
    return config_key({k: v for k, v in arm.flat.items() if k not in SERIES_DROP} | {"": arm.task})


def _where(run: Run) -> str:
    root = run.sweep_root or run.path.parent
    return root.name


def _pick(runs: list[Run]) -> Run:
    """Of runs of one computation: a finished one, else the one that got furthest (then by path)."""
    return min(runs, key=lambda r: (r.status != "finished", -r.rows, str(r.path)))


def _dedupe(runs: list[Run]) -> tuple[list[Run], list[tuple[Run, Run]]]:
    by_seed: dict[Any, list[Run]] = {}
    kept: list[Run] = []
    for r in runs:
        if r.seed is None:
            kept.append(r)
        else:
            by_seed.setdefault(r.seed, []).append(r)
    dups = []
    for same in by_seed.values():
        keep = _pick(same)
        kept.append(keep)
        dups += [(r, keep) for r in same if r is not keep]
    return kept, dups


def varying(arms: Iterable[Arm]) -> list[str]:
    """Dotted effective-config keys whose values differ between ``arms`` (a missing key counts), in label order."""
    flats = [a.flat for a in arms]
    keys = {k for f in flats for k in f}
    out = [k for k in keys if len({json.dumps(canonical(f.get(k, "<missing>")), sort_keys=True) for f in flats}) > 1]
    return sorted(out, key=key_rank)


def _choose(same: list[Arm]) -> list[str]:
    """Fewest keys (greedy: the most telling first) whose values tell ``same`` apart."""
    candidates = varying(same)
    chosen: list[str] = []

    def classes(keys: list[str]) -> int:
        return len({tuple(json.dumps(canonical(a.flat.get(k, "<missing>"))) for k in keys) for a in same})

    def telling(k: str) -> tuple:  # ties: first in rank, then a key some arm sets to a value (not absent, 0)
        rank = key_rank(k)
        set_ = sum(a.flat.get(k, MISSING) not in (MISSING, 0, None, False) for a in same)
        return (rank[0], -set_, *rank[1:])

    while classes(chosen) < len(same) and candidates:
        best = max(sorted(candidates, key=telling), key=lambda k: classes([*chosen, k]))
        if classes([*chosen, best]) == classes(chosen):
            break
        chosen.append(best)
        candidates.remove(best)
    return sorted(chosen, key=key_rank)


def _sort_value(v: Any, descending: bool) -> tuple:
    if v is MISSING:
        return (2, 0.0, "")
    if isinstance(v, (int, float)) and not isinstance(v, bool):
        return (0, -float(v) if descending else float(v), "")
    return (1, 0.0, fmt_value(v))


def _order(arms: list[Arm]) -> list[Arm]:
    """Tasks by name; known channels first; then, by the keys that vary within the task: numbers
    large to small (levels, features per head, ...), the penalty weight small to large, last."""
    out: list[Arm] = []
    for task in sorted({a.task or "" for a in arms}):
        mine = [a for a in arms if (a.task or "") == task]
        # the series (channel and model keys, ...) first, then the penalty weight, then the rest of the loss
        keys = sorted(varying(mine), key=lambda k: (k.startswith("loss."), k != LAM, key_rank(k)))

        def rank(a: Arm) -> tuple:
            ch = CHANNEL_ORDER.index(a.channel) if a.channel in CHANNEL_ORDER else len(CHANNEL_ORDER)
            return (ch, a.channel or "", *(_sort_value(a.flat.get(k, MISSING), k != LAM) for k in keys), a.key)

        out += sorted(mine, key=rank)
    return out


def group(runs: list[Run]) -> list[Arm]:
    """Arms keyed by the runs' effective config (which holds the task); runs whose effective config is
    not known in full (no config in metrics.json, no .hydra/) are also keyed by their sweep."""
    by_key: dict[str, list[Run]] = {}
    for run in runs:
        key = config_key({"task": run.task, "config": run.effective})
        if not run.config_known:
            key += f"|{run.sweep_root or run.path.parent}"
        by_key.setdefault(key, []).append(run)
    arms = []
    for key, members in by_key.items():
        first = _pick(members)
        kept, dups = _dedupe(members)
        arms.append(Arm(key=key, task=first.task, channel=first.channel, channel_label=first.channel_label,
                        config=first.effective, runs=sorted(kept, key=lambda r: str(r.path)), duplicates=dups))
    out = _order(arms)
    _label(out)
    return out


def preset_of(arm: Arm) -> Optional[tuple[str, dict[str, Any]]]:
    """``(name, flat config it sets)`` of the preset the arm was made with (``arm=<name>``), or None."""
    for o in arm.overrides:
        if override_key(o) == PRESET_GROUP:
            name = o.split("=", 1)[1].strip()
            got = preset(name)
            return (name, flatten(got)) if got is not None else None
    return None


def _differs(arm: Arm, key: str, base: Optional[dict[str, Any]]) -> bool:
    """Whether a label part for ``key`` says something of a preset's arm (``base``: what the preset sets):
    a key the preset sets, at another value; another key, where the arm's overrides set it."""
    if base is None:
        return True
    if key in base:
        return canonical(arm.flat.get(key)) != canonical(base[key])
    return key in {override_key(o) for o in arm.overrides}


def _part(arm: Arm, key: str, base: Optional[dict[str, Any]]) -> str:
    """``key=value``; a preset's arm shows a key its overrides set and its effective config drops (a term
    switched off, ``loss.rate=0``) as the override says."""
    value = arm.flat.get(key, MISSING)
    if value is MISSING and base is not None:
        given = [o.split("=", 1)[1] for o in arm.overrides if override_key(o) == key and "=" in o]
        if given:
            return f"{'λ' if key == LAM else key}={given[-1]}"
    return fmt_part(key, value)


def _short_keys(arms: list[Arm]) -> dict[str, str]:
    """Each dotted key by its last part, where no other key of the arms' configs ends the same."""
    keys = {k for a in arms for k in a.flat}
    last: dict[str, list[str]] = {}
    for k in keys:
        last.setdefault(k.rsplit(".", 1)[-1], []).append(k)
    return {ks[0]: leaf for leaf, ks in last.items() if len(ks) == 1 and ks[0] != LAM}


def _join(name: str, parts: list[tuple[str, str]]) -> str:
    return " ".join([name, *(text for _, text in parts)])


def _fit(same: list[Arm], short: dict[str, str]) -> None:
    """Labels of one name longer than :data:`MAX_LABEL`: keys by their last part, then numbered."""
    for i, a in enumerate(same, 1):
        if len(a.label) <= MAX_LABEL:
            continue
        texts = [(k, text if k == LAM or k not in short else f"{short[k]}={text.split('=', 1)[1]}")
                 for k, text in a.parts]
        a.label = _join(a.name, texts)
        if len(a.label) > MAX_LABEL:
            a.label = f"{a.name} #{i}"


def _label(arms: list[Arm]) -> None:
    bases: dict[int, Optional[dict[str, Any]]] = {}
    for a in arms:
        got = preset_of(a)
        a.name, bases[id(a)] = (got[0], got[1]) if got else (a.channel_label, None)
        a.preset_keys = [k for k in (got[1] if got else {}) if not k.endswith(".name")]
    by_name: dict[tuple, list[Arm]] = {}
    for a in arms:
        by_name.setdefault((a.task, a.name), []).append(a)
    for (task, name), same in by_name.items():
        keys = _choose(same) if len(same) > 1 else []
        for a in same:
            a.parts = [(k, _part(a, k, bases[id(a)])) for k in keys if _differs(a, k, bases[id(a)])]
            a.label = _join(name, a.parts)
        texts: dict[str, list[Arm]] = {}
        for a in same:
            texts.setdefault(a.label, []).append(a)
        for clash in (c for c in texts.values() if len(c) > 1):  # what a preset's arm hid tells them apart
            for a in clash:
                a.parts = [(k, fmt_part(k, a.flat.get(k, MISSING))) for k in keys]
                a.label = _join(name, a.parts)
        _fit(same, _short_keys([a for a in arms if a.task == task]))
    # arms whose effective config is not known in full can still collide: add the sweep, then the directory
    for tag in (lambda a: _where(a.runs[0]), lambda a: a.runs[0].path.name):
        by_label: dict[tuple, list[Arm]] = {}
        for a in arms:
            by_label.setdefault((a.task, a.label), []).append(a)
        for same in (s for s in by_label.values() if len(s) > 1):
            for a in same:
                a.label += f" ({tag(a)})"


def is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(float(v))
