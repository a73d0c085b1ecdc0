"""dcomm-report on real runs: a tiny Cora sweep and a second one repeating one of its jobs, launched
through the ``dcomm`` CLI, then reported through the ``dcomm-report`` CLI (slow: ``make test-slow``)."""

from __future__ import annotations

import json
import math
import os
import statistics
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from scipy import stats

from dcomm.report.collect import collect

from report_synth import read_csv

REPO = Path(__file__).resolve().parents[2]
TINY = ["train.epochs=3", "train.patience=0", "train.threads=1", "train.log_every=0", "logger=csv"]


def _run(args: list[str]) -> subprocess.CompletedProcess:
    env = {**os.environ, "WANDB_MODE": "disabled", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
           "PYTHONPATH": os.pathsep.join(filter(None, [str(REPO), os.environ.get("PYTHONPATH")]))}
    return subprocess.run([sys.executable, *args], cwd=REPO, env=env, capture_output=True, text=True, timeout=600)


@pytest.mark.slow
def test_a_real_sweep_reported_through_the_cli(tmp_path, seed_dir):
    data = [f"data.root={tmp_path / 'data'}", f"data.seed_dir={seed_dir}"]
    a = _run(["-m", "dcomm.cli", "-m", "channel=discrete", "channel.levels=4,2", "seed=0,1", *TINY, *data,
              f"hydra.sweep.dir={tmp_path / 'sweeps' / 'a'}"])
    assert a.returncode == 0, a.stderr[-3000:]
    # the same M=2 seed-1 job again, with a penalty schedule that does nothing at lambda 0
    b = _run(["-m", "dcomm.cli", "-m", "channel=discrete", "channel.levels=2", "seed=1", "loss.delay=1",
              "loss.ramp=1", *TINY, *data, f"hydra.sweep.dir={tmp_path / 'sweeps' / 'b'}"])
    assert b.returncode == 0, b.stderr[-3000:]

    ms = {p.parent: json.loads(p.read_text()) for p in sorted((tmp_path / "sweeps").rglob("metrics.json"))}
    assert len(ms) == 5
    for m in ms.values():  # what the report relies on from the runner
        assert m["channel_label"] == f"M={m['levels']}" and m["config"]["channel"]["levels"] == m["levels"]
        assert "threads" not in m["config"]["train"] and "delay" not in m["config"]["loss"]
    (dup,) = [m for p, m in ms.items() if p.parent.name == "b"]
    (orig,) = [m for p, m in ms.items() if p.parent.name == "a" and m["levels"] == 2 and m["seed"] == 1]
    assert dup["config"] == orig["config"]
    for key in ("val_acc", "test_acc", "expected_bits_per_edge", "best_epoch"):
        assert dup[key] == orig[key], key  # the same computation: bit-identical on CPU

    col = collect(tmp_path / "sweeps")  # each job's number is its place in the sweeper's job list
    for sweep in col.sweeps:
        for run in sweep.runs:
            assert sweep.expected[run.job_num] == run.overrides

    out = tmp_path / "docs" / "results" / "tiny"
    rep = _run(["-m", "dcomm.report.cli", str(tmp_path / "sweeps"), "--out", str(out), "--title", "Tiny sweep"])
    assert rep.returncode == 0, rep.stderr[-3000:]
    assert rep.stdout == f"report written to {out / 'report.md'}\n"
    text = (out / "report.md").read_text()
    assert text.startswith("# Tiny sweep\n") and str(tmp_path) not in text
    assert "5 runs (5 finished) in 2 arms, 2 sweeps, 1 duplicates merged" in text
    info = json.loads(next(iter(ms)).joinpath("run_info.json").read_text())
    session = info["sessions"][0]
    if session["git"]["commit"]:
        assert f"`{session['git']['commit']}`" in text
    assert f"- **Machine**: `{session['host']}`: {session['machine']['cpu']}" in text
    assert "- **Torch threads**: 1 (train.threads)" in text

    table = read_csv(out / "table2_cora_levels.csv")
    assert set(table) == {"M=4", "M=2"}
    for arm, levels in (("M=4", 4), ("M=2", 2)):
        mine = [m for p, m in ms.items() if m["levels"] == levels and p.parent.name == "a"]
        row = table[arm]
        assert row["n"] == "2" and row["seeds"] == "0 1"
        values = [m["val_acc"] for m in mine]
        half = stats.t.ppf(0.975, 1) * statistics.stdev(values) / math.sqrt(2)
        assert float(row["val_acc_mean"]) == pytest.approx(statistics.mean(values), rel=1e-12)
        assert float(row["val_acc_ci95"]) == pytest.approx(half, rel=1e-9)
    assert table["M=2"]["duplicates_merged"] == "1"
    top = yaml.safe_load((tmp_path / "sweeps" / "a" / "multirun.yaml").read_text())
    assert top["hydra"]["sweeper"]["_target_"].endswith("Sweeper")
    for name in ("fig5_cora_curves.png", "fig6_acc_vs_bits.png"):
        assert (out / name).is_file() and f"]({name})" in text
