"""The ``dcomm`` command end to end, as a subprocess: one-line errors, a tiny run, a sweep pre-flight.

Each subprocess imports torch (a few seconds), so the file runs 8 of them in all.
"""

from __future__ import annotations

import csv
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import dcomm.data as data

REPO = Path(__file__).resolve().parents[1]


def _dcomm(tmp: Path, *args: str, run_dir: bool = True) -> subprocess.CompletedProcess:
    """Run ``python -m dcomm.cli`` in ``tmp/cwd`` with outputs and data under ``tmp``."""
    cwd = tmp / "cwd"
    cwd.mkdir(exist_ok=True)
    env = {**os.environ, "WANDB_MODE": "disabled", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
           "PYTHONPATH": os.pathsep.join(filter(None, [str(REPO), os.environ.get("PYTHONPATH")]))}
    cmd = [sys.executable, "-m", "dcomm.cli", *args]
    if run_dir:
        cmd.append(f"hydra.run.dir={tmp}/run")
    if not any(a.startswith("data.root=") for a in args):
        cmd.append(f"data.root={tmp}/data")
    return subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=180)


def _assert_one_line_error(proc: subprocess.CompletedProcess, *needles: str) -> str:
    out = proc.stdout + proc.stderr
    assert proc.returncode != 0, out
    assert "Traceback" not in out, out
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, f"expected one stderr line, got {len(lines)}:\n{proc.stderr}"
    line = lines[0]
    assert line.startswith("dcomm: error: "), line
    for needle in needles:
        assert needle in line, f"{needle!r} not in {line!r}"
    return line


def _assert_nothing_written(tmp: Path) -> None:
    assert not (tmp / "run").exists()
    assert not (tmp / "sweep").exists()
    assert not (tmp / "data").exists()  # pre-flight fails before copying any data
    assert list((tmp / "cwd").iterdir()) == []  # no stray outputs/ (Hydra's default dirs)


# -- bad input: one line, non-zero exit, nothing written ---------------------------------------
@pytest.mark.parametrize(
    "override, needles",
    [
        ("channel.levels=1", ("channel.levels", ">= 2", "got 1")),
        ("channel.levels=abc", ("channel.levels", "'abc'", "Integer")),
        ("loss.lam=-1", ("loss.lam", ">= 0", "got -1")),
    ],
    ids=["levels-too-small", "levels-not-int", "lam-negative"],
)
def test_bad_value_is_one_line(tmp_path, override, needles):
    proc = _dcomm(tmp_path, override)
    _assert_one_line_error(proc, *needles)
    _assert_nothing_written(tmp_path)


def test_unknown_channel_lists_allowed_options(tmp_path):
    proc = _dcomm(tmp_path, "channel=nope")
    line = _assert_one_line_error(proc, "channel", "nope")
    allowed = line.split("allowed", 1)[1]
    for option in ("real", "discrete", "gumbel", "bernoulli", "none"):
        assert option in allowed, line
    assert "_schema" not in line, line
    assert "provider=" not in line and "path=" not in line, line
    _assert_nothing_written(tmp_path)


def test_missing_seed_dir_is_one_line(tmp_path):
    proc = _dcomm(tmp_path, "data.seed_dir=/nonexistent")
    _assert_one_line_error(proc, "data.seed_dir", "/nonexistent", "Cora/raw")
    _assert_nothing_written(tmp_path)


def test_corrupt_seed_file_is_one_line(tmp_path, seed_dir):
    seed = tmp_path / "seed"
    (seed / "Cora" / "raw").mkdir(parents=True)
    shutil.copyfile(seed_dir / "Cora.sha256", seed / "Cora.sha256")
    for src in (seed_dir / "Cora" / "raw").iterdir():
        shutil.copyfile(src, seed / "Cora" / "raw" / src.name)
    bad = seed / "Cora" / "raw" / "ind.cora.x"
    buf = bytearray(bad.read_bytes())
    buf[100] ^= 0xFF
    bad.write_bytes(bytes(buf))

    proc = _dcomm(tmp_path, f"data.seed_dir={seed}")
    _assert_one_line_error(proc, "ind.cora.x", "sha256 mismatch")
    _assert_nothing_written(tmp_path)


def test_sweep_with_one_bad_variant_fails_before_any_job(tmp_path):
    proc = _dcomm(tmp_path, "-m", "channel.levels=4,1", "train.epochs=1", f"hydra.sweep.dir={tmp_path}/sweep",
                  run_dir=False)
    _assert_one_line_error(proc, "channel.levels", ">= 2", "got 1")
    _assert_nothing_written(tmp_path)


# -- a tiny successful run ---------------------------------------------------------------------
def test_tiny_run_writes_metrics_and_train_csv(tmp_path, seed_dir):
    proc = _dcomm(tmp_path, "train.epochs=3", "channel=discrete", "channel.levels=4", f"data.seed_dir={seed_dir}")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "Traceback" not in proc.stdout + proc.stderr
    run = tmp_path / "run"

    metrics = json.loads((run / "metrics.json").read_text())
    for key in ("val_acc", "test_acc"):
        assert 0.0 <= metrics[key] <= 1.0, (key, metrics[key])
    for key in ("expected_bits_per_edge", "payload_bits_per_edge", "wire_bits_per_edge"):
        assert metrics[key] > 0, (key, metrics[key])
    assert metrics["wire_bits_per_edge"] >= metrics["payload_bits_per_edge"]
    assert metrics["channel"] == "discrete" and metrics["levels"] == 4

    with (run / "train.csv").open(newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 3
    assert [int(r["epoch"]) for r in rows] == [1, 2, 3]


def test_preflight_processes_the_dataset_once_for_a_sweep_only(tmp_path, seed_dir):
    """Parallel sweep jobs must find Cora processed already (no two workers writing it at once)."""
    from dcomm.cli import preflight

    single, sweep = tmp_path / "single", tmp_path / "sweep"
    preflight([f"data.root={single}", f"data.seed_dir={seed_dir}"])
    assert (single / "Cora" / "raw").is_dir() and not (single / "Cora" / "processed").exists()
    preflight(["-m", "seed=0,1", f"data.root={sweep}", f"data.seed_dir={seed_dir}"])
    assert sorted(p.name for p in (sweep / "Cora" / "processed").iterdir()) == ["data.pt", "pre_filter.pt",
                                                                               "pre_transform.pt"]
