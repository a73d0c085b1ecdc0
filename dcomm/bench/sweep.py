"""``python -m dcomm.bench.sweep``: sweep throughput of launcher=joblib against launcher=local.

Both sides run the same real ``dcomm -m`` Cora sweep (by default channel.levels=16,8 x seed=0,1: 4 jobs of
200 epochs, no early stopping, one torch thread each) as a subprocess, and the wall clock of the
whole command counts: start-up, pre-flight, worker start-up and every job. Cora is processed once
under a fresh data root first, so neither side pays for it. Jobs per minute of each side and the
ratio joblib/local are printed, plus whether both computed the same metrics (they must: same seeds).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def sweep_args(epochs: int, levels: str, seeds: str) -> list[str]:
    """The job overrides of the benchmark sweep (discrete channel, ``levels`` swept)."""
    return ["channel=discrete", f"channel.levels={levels}", f"seed={seeds}", f"train.epochs={epochs}", "train.patience=0", "train.threads=1",
            "train.log_every=0"]


def run_sweep(launcher: list[str], jobs: list[str], data: list[str], out: Path) -> tuple[float, float]:
    """Wall-clock and CPU seconds (user + system, the command and the workers it waited for) of one
    ``dcomm -m`` sweep into ``out``; raises with the tail of its output on failure."""
    env = {**os.environ, "WANDB_MODE": "disabled", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
           "PYTHONPATH": os.pathsep.join(filter(None, [str(REPO), os.environ.get("PYTHONPATH")]))}
    cmd = [sys.executable, "-m", "dcomm.cli", "-m", *launcher, *jobs, *data, f"hydra.sweep.dir={out}"]
    out.parent.mkdir(parents=True, exist_ok=True)
    cpu0, t0 = _children_cpu(), time.perf_counter()
    proc = subprocess.run(cmd, cwd=out.parent, env=env, capture_output=True, text=True)
    seconds, cpu = time.perf_counter() - t0, _children_cpu() - cpu0
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed ({proc.returncode}):\n{(proc.stdout + proc.stderr)[-3000:]}")
    return seconds, cpu


def _children_cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def metrics(sweep_dir: Path) -> dict[str, dict]:
    """``{job folder: metrics.json}`` without timings."""
    return {p.parent.name: {k: v for k, v in json.loads(p.read_text()).items() if "seconds" not in k}
            for p in sorted(sweep_dir.glob("*/metrics.json"))}


def _load() -> str:
    return ", ".join(f"{x:.2f}" for x in os.getloadavg())


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(prog="python -m dcomm.bench.sweep", description=__doc__.splitlines()[0])
    p.add_argument("--epochs", type=int, default=200, help="epochs per job (default 200, no early stopping)")
    p.add_argument("--levels", default="16,8", help="channel.levels sweep (default 16,8)")
    p.add_argument("--seeds", default="0,1", help="seed sweep (default 0,1)")
    p.add_argument("--n-jobs", type=int, default=2, help="joblib workers (default 2)")
    p.add_argument("--seed-dir", default=None, help="data.seed_dir (default: dcomm's)")
    p.add_argument("--out", type=Path, default=None, help="keep the sweeps here (default: a temporary folder)")
    args = p.parse_args(argv)

    from dcomm.data import load_planetoid

    jobs = sweep_args(args.epochs, args.levels, args.seeds)
    n = len(args.levels.split(",")) * len(args.seeds.split(","))
    with tempfile.TemporaryDirectory(prefix="dcomm-bench-sweep-") as tmp:
        out = args.out or Path(tmp)
        if any((out / side).exists() for side in ("local", "joblib")):  # finished jobs would be skipped
            p.error(f"--out {out} already holds a local/ or joblib/ sweep")
        data = [f"data.root={out / 'data'}"] + ([f"data.seed_dir={args.seed_dir}"] if args.seed_dir else [])
        load_planetoid("Cora", out / "data", args.seed_dir)  # processed once, before either side is timed
        load_before = _load()
        sides = {"local": ["launcher=local"], f"joblib ({args.n_jobs} jobs)":
                 ["launcher=joblib", f"hydra.launcher.n_jobs={args.n_jobs}"]}
        measured = {name: run_sweep(launcher, jobs, data, out / name.split()[0]) for name, launcher in sides.items()}
        same = metrics(out / "local") == metrics(out / "joblib")
        found = len(metrics(out / "local"))
    seconds = {name: wall for name, (wall, _) in measured.items()}
    cpu = {name: c for name, (_, c) in measured.items()}
    rate = {name: 60 * n / s for name, s in seconds.items()}
    local, joblib = rate.values()
    print(f"Cora sweep, {n} jobs ({' '.join(jobs)}), wall clock of the whole dcomm -m command:")
    for name in sides:
        print(f"  {name:16s} {seconds[name]:7.1f} s  {rate[name]:6.2f} jobs/min  (CPU {cpu[name]:6.1f} s)")
    print(f"  ratio joblib/local = {joblib / local:.2f}x (target >= 1.7x); CPU joblib/local = "
          f"{cpu[list(sides)[1]] / cpu['local']:.2f} (the workers' start-up; wall clock needs an idle machine)")
    print(f"  same metrics on both sides: {'yes' if same and found == n else 'NO'} ({found} jobs)")
    print(f"  load average (1, 5, 15 min) before: {load_before}; after: {_load()}; cores: {os.cpu_count()}")


if __name__ == "__main__":
    main()
