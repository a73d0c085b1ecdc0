"""Synthetic run folders, as ``dcomm`` leaves them, for the report's tests (no training).

Each run gets ``.hydra/{config,overrides,hydra}.yaml``, ``train.csv``, ``run_info.json`` and, when
finished, ``metrics.json`` with the effective ``config`` and ``channel_label``; a basic sweep also
gets ``multirun.yaml``. Metric values are deterministic functions of the arm and seed.
"""

from __future__ import annotations

import copy
import csv
import json
import math
import random
import struct
import zlib
from pathlib import Path
from typing import Any, Callable, Optional, Sequence

import yaml

from dcomm.report.collect import effective_config, expand_basic, expand_dcomm

COMMIT = "0123456789abcdef0123456789abcdef01234567"
HOST = "synth-host"
CPU = "Synthetic CPU @ 3.0GHz"
BASIC = "hydra._internal.core_plugins.basic_sweeper.BasicSweeper"
DCOMM = "hydra_plugins.dcomm_sweeper.dcomm_sweeper.DcommSweeper"
CHANNELS: dict[str, dict[str, Any]] = {  # each channel's config, as conf/channel/*.yaml
    "real": {"name": "real"}, "none": {"name": "none"},
    "discrete": {"name": "discrete", "levels": 16, "dither": "shared", "out_of_range": "error", "seed": None},
    "gumbel": {"name": "gumbel", "levels": 16, "temperature": 1.0}, "bernoulli": {"name": "bernoulli", "bits": 40}}
OPTUNA = "hydra_plugins.hydra_optuna_sweeper.optuna_sweeper.OptunaSweeper"

CORA_BASE: dict[str, Any] = {
    "channel": {"name": "discrete", "levels": 16, "dither": "shared", "out_of_range": "error", "seed": None},
    "loss": {"name": "length", "lam": 0.0, "delay": 0, "ramp": 0},
    "model": {"name": "gat", "hidden": 8, "heads": 8, "out_heads": 1, "dropout": 0.6, "dither": "edge",
              "sender_gain": 10.0, "bias_gain": 20.0, "bias_init": 0.0, "receiver_gain": 1.0,
              "receiver_offset": 0.0},
    "train": {"name": "cora", "epochs": 12, "patience": 0, "lr": 0.005, "weight_decay": 0.0005, "log_every": 0,
              "threads": 1, "checkpoint_every": 50},
    "env": None,
    "task": {"name": "cora", "dataset": "Cora"},
    "arm": None, "grid_arm": None,
    "logger": {"name": "csv"}, "seed": 0, "objectives": None, "resume": None, "progress": None,
    "data": {"root": "/somewhere/data", "seed_dir": None, "verify": True},
}
GRID_BASE: dict[str, Any] = {
    **copy.deepcopy(CORA_BASE),
    "model": {"name": "ffcomm", "message_size": 10, "conv1": 16, "conv2": 32, "hidden": 128},
    "train": {"name": "a2c", "algo": "a2c", "env_steps": 4096, "steps_per_update": 8, "lr": 0.002,
              "eval_every": 1024, "threads": 1, "checkpoint_every": 25, "log_every": 0},
    "env": {"name": "gridnav", "size": 5, "agents": 2, "max_steps": 8, "num_envs": 16},
    "task": {"name": "gridnav", "target_ratio": 1.2, "stop_at_target": False},
}
# what each preset arm sets, as conf/arm/*.yaml and conf/grid_arm/*.yaml do
ARMS: dict[str, dict[str, Any]] = {
    "real8": {"channel": {"name": "real"}, "loss": {"lam": 0}, "model": {"hidden": 8}},
    "real1": {"channel": {"name": "real"}, "loss": {"lam": 0}, "model": {"hidden": 1}},
    "m16": {"channel": {"levels": 16}, "loss": {"lam": 0}},
    "m8": {"channel": {"levels": 8}, "loss": {"lam": 0}},
    "m2": {"channel": {"levels": 2}, "loss": {"lam": 0}},
    "m2_wide": {"channel": {"levels": 2}, "loss": {"lam": 0}, "model": {"heads": 16, "out_heads": 8}},
    "m16_h4": {"channel": {"levels": 16}, "loss": {"lam": 0}, "model": {"hidden": 4}},
    **{f"m{m}_lam{lam}": {"channel": {"levels": m}, "loss": {"lam": float(lam), "delay": 100 * (lam != "0"),
                                                               "ramp": 100 * (lam != "0")}}
       for m in (16, 8) for lam in ("0", "1e-3", "1e-1", "0.3")},
    "m16_h4_lam1e-1": {"channel": {"levels": 16}, "loss": {"lam": 0.1, "delay": 100, "ramp": 100},
                       "model": {"hidden": 4}},
    # grid arms
    "g_m16": {"channel": {"levels": 16}, "model": {"message_size": 10}},
    "g_m2_n2": {"channel": {"levels": 2}, "model": {"message_size": 2}},
    "g_real": {"channel": {"name": "real"}, "model": {"message_size": 10}},
    "g_rcl40": {"channel": {"name": "bernoulli", "bits": 40}, "model": {"message_size": 10}},
}


VMAS_BASE = {**CORA_BASE, "task": {"name": "vmas"}, "env": {"name": "vmas", "scenario": "simple_reference", "comm": 0},
             "model": {"name": "mlpcomm", "message_size": 10}, "train": {"name": "a2c", "threads": 1}}


def channel_label(channel: dict[str, Any]) -> str:
    """What each channel calls itself (``metrics.json`` ``channel_label``)."""
    name = channel.get("name")
    if name == "discrete":
        return f"M={channel['levels']}"
    if name == "gumbel":
        return f"Gumbel M={channel['levels']}"
    if name == "bernoulli":
        return f"RCL {channel['bits']} bits"
    return str(name)


def _merge(base: dict[str, Any], extra: dict[str, Any]) -> dict[str, Any]:
    out = copy.deepcopy(base)
    for k, v in extra.items():
        if k == "channel" and "name" in v and v["name"] != out["channel"].get("name"):
            out["channel"] = {}  # another channel: another schema
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = _merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


def compose(overrides: Sequence[str], base: Optional[dict[str, Any]] = None) -> dict[str, Any]:
    """The composed config (``.hydra/config.yaml``) of a job's overrides."""
    cfg = copy.deepcopy(base if base is not None else CORA_BASE)
    for o in overrides:
        key, value = o.split("=", 1)
        key = key.lstrip("+")
        if key in ("arm", "grid_arm"):
            cfg = _merge(cfg, ARMS[value])
            cfg[key] = value
            continue
        if key == "experiment":
            continue
        if key == "channel":  # a group choice
            cfg["channel"] = copy.deepcopy(CHANNELS[value])
            continue
        node = cfg
        *path, leaf = key.split(".")
        for p in path:
            node = node.setdefault(p, {})
        node[leaf] = yaml.safe_load(value)
    return cfg


def _rng(*parts: Any) -> random.Random:
    return random.Random(zlib.crc32(json.dumps(parts, sort_keys=True, default=str).encode()))


def cora_values(cfg: dict[str, Any]) -> dict[str, Any]:
    rng = _rng(effective_config(cfg), cfg["seed"])
    ch, lam = cfg["channel"], float(cfg["loss"]["lam"])
    levels = ch.get("levels")
    bits = 2272.0 if ch["name"] == "real" else 71 * math.log2(levels or 2) * 4 / (1 + 100 * lam)
    return {"best_epoch": rng.randint(3, 12), "epochs_run": 12, "val_acc": 0.70 + 0.08 * rng.random(),
            "test_acc": 0.72 + 0.08 * rng.random(), "expected_bits_per_edge": bits * (0.9 + 0.2 * rng.random()),
            "payload_bits_per_edge": bits, "framed_bits_per_edge": bits * 0.8, "train_seconds": 10 * rng.random()}


def cora_curve(cfg: dict[str, Any], rows: int = 12) -> list[dict[str, float]]:
    rng = _rng("curve", effective_config(cfg), cfg["seed"])
    return [{"epoch": e, "loss": 2.0 / e + 0.1 * rng.random(), "task_loss": 1.9 / e, "penalty": 0.0,
             "train_acc": 1 - 1 / (e + 1), "val_loss": 1.5 / e, "val_acc": 0.5 + 0.02 * e + 0.01 * rng.random(),
             "test_acc": 0.5 + 0.02 * e} for e in range(1, rows + 1)]


def grid_values(cfg: dict[str, Any]) -> dict[str, Any]:
    rng = _rng(effective_config(cfg), cfg["seed"])
    reached = cfg["task"]["target_ratio"] >= 100
    return {"message_size": cfg["model"]["message_size"], "algo": "a2c", "env_steps": 4096, "updates": 32,
            "target_ratio": cfg["task"]["target_ratio"], "steps_to_target": 1024 if reached else None,
            "final_mean_length": 6 + rng.random(), "eval_success_rate": 0.5 + 0.3 * rng.random(),
            "eval_len_over_oracle": 1.5 + rng.random(), "eval_mean_length": 6.0, "eval_mean_return": -1.0,
            "eval_return_over_oracle": 0.6 + 0.1 * rng.random(), "eval_payload_bits_per_message": 40.0,
            "eval_on_change_bits_per_episode": 7 + rng.random(), "eval_messages_sent_per_episode": 1 + rng.random(),
            "train_seconds": 5.0, "env_steps_per_s": 800.0}


def grid_curve(cfg: dict[str, Any], rows: int = 4) -> list[dict[str, float]]:
    rng = _rng("curve", effective_config(cfg), cfg["seed"])
    return [{"env_steps": 1024 * i, "updates": 8 * i, "episodes": 100 * i, "mean_return": -5 + i + rng.random(),
             "mean_length": 8 - i * 0.5 + rng.random(), "success_rate": 0.1 * i, "seconds": 1.0 * i}
            for i in range(1, rows + 1)]


def write_run(run_dir: Path, cfg: dict[str, Any], overrides: Sequence[str], *, finished: bool = True,
              values: Optional[Callable[[dict], dict]] = None, curve: Optional[Callable[[dict], list]] = None,
              hydra: Optional[dict[str, Any]] = None, started: str = "2025-03-01T10:00:00+00:00",
              commit: str = COMMIT, dirty: bool = False, host: str = HOST, rows: Optional[int] = None,
              label: Any = True) -> Path:
    """One run directory; ``rows`` cuts train.csv short (an interrupted run); ``label``: the
    ``channel_label`` (True: the channel's own, False: none, as an older metrics.json)."""
    task = cfg["task"]["name"]
    values = values or {"cora": cora_values, "gridnav": grid_values}[task]
    curve = curve or {"cora": cora_curve, "gridnav": grid_curve}[task]
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / ".hydra").mkdir(exist_ok=True)
    (run_dir / ".hydra" / "config.yaml").write_text(yaml.safe_dump(cfg, sort_keys=False))
    (run_dir / ".hydra" / "overrides.yaml").write_text(yaml.safe_dump(list(overrides)))
    if hydra is not None:
        (run_dir / ".hydra" / "hydra.yaml").write_text(yaml.safe_dump({"hydra": hydra}))
    table = curve(cfg)
    if rows is not None:
        table = table[:rows]
    if table:
        header = list(table[0])
        lines = [",".join(header)] + [",".join("" if r[h] is None else repr(r[h]) for h in header) for r in table]
        (run_dir / "train.csv").write_text("\r\n".join(lines) + "\r\n")
    info = {"config": cfg, "overrides": list(overrides), "git": {"commit": commit, "dirty": dirty},
            "python": "3.11.9", "packages": {"torch": "2.13.0", "numpy": "2.0.0"},
            "sessions": [{"started": started, "resumed": False, "git": {"commit": commit, "dirty": dirty},
                          "host": host, "argv": list(overrides), "env": {"OMP_NUM_THREADS": "1"},
                          "machine": {"cpu": CPU, "cores": 16, "usable_cores": 2, "platform": "Linux-6.1-x86_64",
                                      "torch_threads": 16}}]}
    (run_dir / "run_info.json").write_text(json.dumps(info, indent=1))
    if finished:
        ch = cfg["channel"]
        metrics = {"task": task, "channel": ch["name"], "levels": ch.get("levels"), "lam": cfg["loss"]["lam"],
                   "seed": cfg["seed"], **values(cfg), "config": effective_config(cfg)}
        if label:
            metrics["channel_label"] = channel_label(ch) if label is True else label
            metrics["framed_format"] = "big-endian float32, no header" if ch["name"] == "real" else \
                "Elias-gamma per element, 19-byte header with a CRC32"
        if "dataset" in cfg["task"]:
            metrics["dataset"] = cfg["task"]["dataset"]
        (run_dir / "metrics.json").write_text(json.dumps(metrics, indent=1))
    return run_dir


def dirname(num: int, overrides: Sequence[str]) -> str:
    return f"{num}_{','.join(o for o in overrides if not o.startswith(('hydra.', 'data.')))}"  # as conf/config.yaml


def write_sweep(root: Path, params: dict[str, str], task_overrides: Sequence[str] = (), *,
                base: Optional[dict[str, Any]] = None, skip: Sequence[int] = (), unfinished: Sequence[int] = (),
                started: str = "2025-03-01T10:00:00+00:00", arms: Optional[list[str]] = None,
                **run_kw: Any) -> list[Path]:
    """A multirun: ``multirun.yaml`` and one run per job (``skip``: jobs never started, ``unfinished``:
    jobs without metrics.json and half their train.csv); the basic sweeper, or with ``arms`` the dcomm one."""
    root.mkdir(parents=True, exist_ok=True)
    sweeper = {"_target_": BASIC if arms is None else DCOMM, "max_batch_size": None, "params": dict(params)}
    if arms is not None:
        sweeper["arms"] = list(arms)
    top = {**compose(list(task_overrides), base),
           "hydra": {"mode": "MULTIRUN", "sweep": {"dir": str(root), "subdir": "${hydra.job.num}"},
                     "sweeper": sweeper, "overrides": {"hydra": [], "task": list(task_overrides)}}}
    (root / "multirun.yaml").write_text(yaml.safe_dump(top, sort_keys=False))
    out = []
    jobs = expand_basic(params, list(task_overrides)) if arms is None else \
        expand_dcomm(params, arms, list(task_overrides))
    for num, job in enumerate(jobs):
        if num in skip:
            continue
        run_dir = root / dirname(num, job)
        hydra = {"mode": "MULTIRUN", "sweeper": sweeper, "sweep": {"dir": str(root)},
                 "runtime": {"output_dir": str(run_dir), "cwd": str(root.parent)}, "job": {"num": num}}
        out.append(write_run(run_dir, compose(job, base), job, hydra=hydra, finished=num not in unfinished,
                             rows=6 if num in unfinished else None, started=started, **run_kw))
    return out


def write_optuna(root: Path, lams: Sequence[float], *, results: bool = True) -> list[Path]:
    """An Optuna study over ``loss.lam`` (M=8), objectives (val_acc, expected_bits_per_edge)."""
    sweeper = {"_target_": OPTUNA, "n_trials": len(lams), "n_jobs": 1, "direction": ["maximize", "minimize"],
               "params": {"loss.lam": "choice(0,0.001,0.1,0.3)"}}
    out, sols = [], []
    for num, lam in enumerate(lams):
        over = ["arm=m8_lam0", f"loss.lam={lam}", "objectives=[val_acc,expected_bits_per_edge]"]
        cfg = compose(over)
        cfg["objectives"] = ["val_acc", "expected_bits_per_edge"]
        run_dir = root / str(num)
        hydra = {"mode": "MULTIRUN", "sweeper": sweeper, "sweep": {"dir": str(root)},
                 "runtime": {"output_dir": str(run_dir), "cwd": str(root.parent)}, "job": {"num": num}}
        out.append(write_run(run_dir, cfg, over, hydra=hydra))
        m = json.loads((run_dir / "metrics.json").read_text())
        sols.append({"params": {"loss.lam": lam}, "values": [m["val_acc"], m["expected_bits_per_edge"]]})
    if results:
        pts = [s["values"] for s in sols]
        front = [s for s, p in zip(sols, pts)
                 if not any(q[0] >= p[0] and q[1] <= p[1] and q != p for q in pts)]
        (root / "optimization_results.yaml").write_text(yaml.safe_dump({"name": "optuna", "solutions": front}))
    return out


def read_csv(path: Path) -> dict[str, dict[str, str]]:
    with open(path, newline="") as f:
        return {row["arm"]: row for row in csv.DictReader(f)}


def assert_png(path: Path) -> None:
    import matplotlib.image as mpimg

    raw = path.read_bytes()
    assert raw[:8] == b"\x89PNG\r\n\x1a\n" and raw[12:16] == b"IHDR"
    width, height = struct.unpack(">II", raw[16:24])
    assert width > 300 and height > 200
    assert mpimg.imread(path).shape[:2] == (height, width)  # decodes in full


def sweep_metrics(sweep: Path) -> list[dict]:
    """Every metrics.json below ``sweep``, in path order."""
    return [json.loads(p.read_text()) for p in sorted(sweep.rglob("metrics.json"))]


def t_ci(values: list[float]) -> tuple[float, float]:
    """Mean and 95% Student-t half-width of ``values`` (what the report's tables print)."""
    from scipy import stats
    import statistics

    n = len(values)
    return statistics.mean(values), stats.t.ppf(0.975, n - 1) * statistics.stdev(values) / math.sqrt(n)
