"""dcomm-report on real runs: tiny Cora and grid sweeps, a tiny Optuna study, launched through the CLI."""

from __future__ import annotations

import csv
import json
import math
import os
import shutil
import statistics
import struct
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest
import yaml
from scipy import stats

from dcomm import reference
from dcomm.report.arms import group
from dcomm.report.collect import collect, expand_basic
from dcomm.report.document import build_report
from dcomm.report.figures import pareto_fronts
from dcomm.report.stats import band, mean_ci, median_or_none, pareto_mask

REPO = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
CORA = ["train.epochs=5", "train.patience=0", "train.threads=1", "train.log_every=0"]
# 8-step episodes: every 512-step window ends some, so a reachable target holds at two points in a row
GRID = ["task=gridnav", "env.size=5", "env.max_steps=8", "env.num_envs=16", "train.env_steps=1536",
        "train.eval_every=512", "train.threads=1"]


def _dcomm(args: list[str]) -> subprocess.CompletedProcess:
    env = {**os.environ, "WANDB_MODE": "disabled"}
    # logger=csv: no wandb offline files (seconds per run)
    return subprocess.run([str(BIN / "dcomm"), *args, "logger=csv"], cwd=REPO, env=env, capture_output=True,
                          text=True, timeout=900)


@pytest.fixture(scope="session")
def runs(tmp_path_factory, seed_dir) -> dict[str, Path]:
    """The real runs every test reads, launched at once: a Cora sweep, a grid sweep, one grid run
    and a 3-trial Optuna study (each Cora launch copies the raw data into its own data.root)."""
    root = tmp_path_factory.mktemp("report_runs")

    def data(name: str) -> list[str]:
        return [f"data.root={root / 'data' / name}", f"data.seed_dir={seed_dir}"]

    jobs = {
        "cora": ["-m", "arm=real8,m2", "seed=0,1", *CORA, *data("cora"), f"hydra.sweep.dir={root / 'cora'}"],
        "grid": ["-m", "grid_arm=m16,m2_n2", "seed=0,1", *GRID, "task.target_ratio=1.0",
                 f"hydra.sweep.dir={root / 'grid'}"],
        "grid_single": ["grid_arm=rcl40", *GRID, "task.target_ratio=100", "task.stop_at_target=true", f"hydra.run.dir={root / 'grid_single'}"],
        "optuna": ["-m", "hydra/sweeper=optuna", "hydra.sweeper.n_trials=3", "hydra.sweeper.n_jobs=1",
                   "hydra.sweeper.sampler.seed=0", "hydra.sweeper.direction=[maximize,minimize]",
                   "objectives=[val_acc,expected_bits_per_edge]", "loss.lam=choice(0,0.3,1,3)", "arm=m8_lam0",
                   *CORA, *data("optuna"), f"hydra.sweep.dir={root / 'optuna'}"],
    }
    with ThreadPoolExecutor(len(jobs)) as pool:
        done = dict(zip(jobs, pool.map(_dcomm, jobs.values())))
    for name, proc in done.items():
        assert proc.returncode == 0, f"{name}: {proc.stderr[-3000:]}"
    return {name: root / name for name in jobs}


def _metrics(sweep: Path) -> list[dict]:
    return [json.loads(p.read_text()) for p in sorted(sweep.rglob("metrics.json"))]


def _csv(path: Path) -> dict[str, dict[str, str]]:
    with open(path, newline="") as f:
        return {row["arm"]: row for row in csv.DictReader(f)}


def _t_ci(values: list[float]) -> tuple[float, float]:
    n = len(values)
    return statistics.mean(values), stats.t.ppf(0.975, n - 1) * statistics.stdev(values) / math.sqrt(n)


def _assert_png(path: Path) -> None:
    import matplotlib.image as mpimg

    raw = path.read_bytes()
    assert raw[:8] == b"\x89PNG\r\n\x1a\n" and raw[12:16] == b"IHDR"
    width, height = struct.unpack(">II", raw[16:24])
    assert width > 300 and height > 200
    assert mpimg.imread(path).shape[:2] == (height, width)  # decodes in full


def _run_dir(sweep: Path, **match: str) -> Path:
    for over in sweep.rglob(".hydra/overrides.yaml"):
        items = dict(o.split("=", 1) for o in yaml.safe_load(over.read_text()))
        if all(items.get(k) == v for k, v in match.items()):
            return over.parent.parent
    raise AssertionError(f"no run with {match} in {sweep}")


def test_cora_table2_is_the_runs_mean_and_t_ci(runs, tmp_path):
    report = build_report(collect(runs["cora"]), tmp_path)
    table = _csv(tmp_path / "table2_cora_levels.csv")
    thesis = {r["levels"]: float(r["val_accuracy"]) for r in reference.load("table2")}
    by_arm = {"real (8/head)": ("real", None, "real"), "discrete M=2": ("discrete", 2, "2")}
    assert set(table) == set(by_arm)
    text = report.read_text()
    for arm, (channel, levels, ref) in by_arm.items():
        ms = [m for m in _metrics(runs["cora"]) if m["channel"] == channel and m["levels"] == levels]
        assert sorted(m["seed"] for m in ms) == [0, 1]
        row = table[arm]
        assert row["n"] == "2" and row["seeds"] == "0 1" and row["unfinished"] == "0"
        for key in ("val_acc", "test_acc", "expected_bits_per_edge", "wire_bits_per_edge"):
            values = [m[key] for m in ms]
            mean, ci = _t_ci(values)
            assert float(row[f"{key}_mean"]) == pytest.approx(mean, rel=1e-12, abs=1e-15)
            if ci:
                assert float(row[f"{key}_ci95"]) == pytest.approx(ci, rel=1e-9)
            else:
                assert float(row[f"{key}_ci95"]) == 0.0
        assert float(row["thesis_val_acc"]) == thesis[ref]
        mean, ci = _t_ci([m["val_acc"] for m in ms])
        assert f"| {arm} | 2 | {mean:.4f} ± {ci:.4f} | {thesis[ref]:.4f} |" in text
    assert "4 expected jobs, 4 finished, 0 unfinished, 0 never started" in text
    assert not (tmp_path / "table3_cora_penalty.csv").exists()  # no lambda > 0: no Table 3
    for name in ("fig5_cora_curves.png", "fig6_acc_vs_bits.png"):
        _assert_png(tmp_path / name)
        assert f"]({name})" in text
    with open(tmp_path / "runs.csv", newline="") as f:
        assert sorted(r["status"] for r in csv.DictReader(f)) == ["finished"] * 4


def test_expected_jobs_follow_the_basic_sweepers_order(runs):
    top = yaml.safe_load((runs["cora"] / "multirun.yaml").read_text())["hydra"]
    jobs = expand_basic(top["sweeper"]["params"], top["overrides"]["task"])
    assert len(jobs) == 4
    for hydra_yaml in runs["cora"].rglob(".hydra/hydra.yaml"):
        num = yaml.safe_load(hydra_yaml.read_text())["hydra"]["job"]["num"]
        assert jobs[num] == yaml.safe_load((hydra_yaml.parent / "overrides.yaml").read_text())


def test_partial_sweep_says_what_is_missing(runs, tmp_path):
    sweep = tmp_path / "sweep"
    shutil.copytree(runs["cora"], sweep)
    interrupted = _run_dir(sweep, arm="m2", seed="1")
    (interrupted / "metrics.json").unlink()
    gone = _run_dir(sweep, arm="real8", seed="1")
    gone_overrides = yaml.safe_load((gone / ".hydra" / "overrides.yaml").read_text())
    shutil.rmtree(gone)
    out = tmp_path / "report"
    text = build_report(collect(sweep), out).read_text()
    assert "PARTIAL: 1 unfinished, 1 never started (of 4 expected jobs)" in text
    assert "4 expected jobs, 2 finished, 1 unfinished, 1 never started" in text
    rows = len((interrupted / "train.csv").read_text().splitlines()) - 1
    assert f"- `{interrupted.relative_to(sweep)}`: {rows} rows of train.csv" in text
    assert f"#1: {' '.join(gone_overrides)}" in text
    table = _csv(out / "table2_cora_levels.csv")
    kept = json.loads((_run_dir(sweep, arm="m2", seed="0") / "metrics.json").read_text())
    assert table["discrete M=2"]["n"] == "1" and table["discrete M=2"]["unfinished"] == "1"
    assert float(table["discrete M=2"]["val_acc_mean"]) == kept["val_acc"]
    assert table["discrete M=2"]["val_acc_ci95"] == ""  # one seed: no interval
    assert "| discrete M=2 | 1 (+1 unfinished) |" in text
    _assert_png(out / "fig5_cora_curves.png")  # the unfinished run's train.csv still draws


def test_single_run_directory_through_the_cli(runs, tmp_path):
    run = tmp_path / "run"
    shutil.copytree(_run_dir(runs["cora"], arm="m2", seed="0"), run)
    proc = subprocess.run([str(BIN / "dcomm-report"), str(run)], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout == f"report written to {run / 'report' / 'report.md'}\n"
    assert "dcomm-report: found 1 runs (1 finished)" in proc.stderr
    text = (run / "report" / "report.md").read_text()
    assert "- a single run directory (finished)" in text
    m = json.loads((run / "metrics.json").read_text())
    row = _csv(run / "report" / "table2_cora_levels.csv")["discrete M=2"]
    assert row["n"] == "1" and float(row["val_acc_mean"]) == m["val_acc"]
    assert float(row["test_acc_mean"]) == m["test_acc"]


def test_bad_paths_are_one_line_and_exit_2(tmp_path, capsys):
    from dcomm.report.cli import main

    (tmp_path / "empty").mkdir()
    (tmp_path / "afile").write_text("x")
    for path, what in ((tmp_path / "nope", "no such directory"), (tmp_path / "empty", "no runs found"),
                       (tmp_path / "afile", "not a directory")):
        with pytest.raises(SystemExit) as exc:
            main([str(path)])
        assert exc.value.code == 2
        out, err = capsys.readouterr()
        assert out == "" and len(err.splitlines()) == 1 and err.startswith(f"dcomm-report: error: {path}: {what}")
    assert not (tmp_path / "empty" / "report").exists()


def _steps_cell(v) -> str:
    assert v is None or v < 10_000  # the tiny runs' step counts print as plain integers
    return "not reached" if v is None else str(v)


def test_grid_sweep_steps_table_and_capacity_figure(runs, tmp_path):
    text = build_report(collect(runs["grid"]), tmp_path).read_text()
    table = _csv(tmp_path / "rl_steps_to_target.csv")
    ms = _metrics(runs["grid"])
    for arm, (levels, size) in {"M=16, length 10": (16, 10), "M=2, length 2": (2, 2)}.items():
        mine = sorted((m for m in ms if m["levels"] == levels and m["message_size"] == size), key=lambda m: m["seed"])
        assert [m["seed"] for m in mine] == [0, 1]
        row = table[arm]
        for m in mine:
            assert m["steps_to_target"] is None  # length <= 1.0 x oracle at two points in a row: never here
            assert row[f"steps_to_target_seed{m['seed']}"] == "not reached"
        assert row["median_steps_to_target"] == "not reached"
        cells = "; ".join(f"s{m['seed']}: {_steps_cell(m['steps_to_target'])}" for m in mine)
        assert f"| {arm} | not reached | {cells} |" in text
        mean, ci = _t_ci([m["eval_len_over_oracle"] for m in mine])
        assert float(row["eval_len_over_oracle_mean"]) == pytest.approx(mean, rel=1e-12)
        assert float(row["eval_len_over_oracle_ci95"]) == pytest.approx(ci, rel=1e-9)
    _assert_png(tmp_path / "fig4_rl_capacity.png")  # two (levels, length) capacities
    assert not (tmp_path / "fig3_rl_channels.png").exists()  # only the discrete channel: no channel figure


def test_grid_single_run_reaches_its_target(runs, tmp_path):
    text = build_report(collect(runs["grid_single"]), tmp_path).read_text()
    m = json.loads((runs["grid_single"] / "metrics.json").read_text())
    assert m["channel"] == "bernoulli" and isinstance(m["steps_to_target"], int)  # ratio <= 100 always holds
    # stop_at_target: training ends at the second eval point in a row that meets the target (of 1536 steps)
    assert m["steps_to_target"] == 512 and m["env_steps"] == 1024 and m["final_len_over_oracle"] <= 100
    row = _csv(tmp_path / "rl_steps_to_target.csv")["RCL, 40 bits"]
    assert int(float(row["median_steps_to_target"])) == m["steps_to_target"]
    assert row["steps_to_target_seed0"] == str(m["steps_to_target"])
    assert f"| RCL, 40 bits | {_steps_cell(m['steps_to_target'])} | s0: {m['steps_to_target']} |" in text
    _assert_png(tmp_path / "fig3_rl_channels.png")


def test_optuna_pareto_front_from_results_and_from_runs(runs, tmp_path):
    col = collect(runs["optuna"])
    (sweep,) = col.sweeps
    assert sweep.sweeper == "optuna" and sweep.n_expected == 3 and sweep.never_started() == []
    assert sweep.objectives == ["val_acc", "expected_bits_per_edge"]
    results = yaml.safe_load((runs["optuna"] / "optimization_results.yaml").read_text())
    (front,), notes = pareto_fronts(col.sweeps)
    assert notes == [] and front[:2] == ("expected_bits_per_edge", "val_acc")
    want = sorted((s["values"][1], s["values"][0]) for s in results["solutions"])
    assert sorted(map(tuple, front[2].tolist())) == want and front[3] == "optimization_results.yaml"
    text = build_report(col, tmp_path / "a").read_text()
    assert "Optuna Pareto front (val_acc vs expected_bits_per_edge), optimization_results.yaml" in text
    _assert_png(tmp_path / "a" / "fig6_acc_vs_bits.png")

    # without the results file (an interrupted study) the front comes from the finished trials
    copy = tmp_path / "study"
    shutil.copytree(runs["optuna"], copy)
    (copy / "optimization_results.yaml").unlink()
    for hydra_yaml in list(copy.rglob(".hydra/hydra.yaml")):
        if yaml.safe_load(hydra_yaml.read_text())["hydra"]["job"]["num"] == 2:
            shutil.rmtree(hydra_yaml.parent.parent)
    col = collect(copy)
    assert col.sweeps[0].never_started() == ["trial #2"]
    (front,), _ = pareto_fronts(col.sweeps)
    pts = [(m["expected_bits_per_edge"], m["val_acc"]) for m in _metrics(copy)]
    best = [p for p in pts if not any(q[0] <= p[0] and q[1] >= p[1] and q != p for q in pts)]
    assert sorted(map(tuple, front[2].tolist())) == sorted(best)
    assert front[3] == "computed from 2 finished trials (no optimization_results.yaml)"


def test_arms_are_overrides_minus_seed_labelled_from_metrics(runs):
    arms = group(collect(runs["cora"]).runs)
    assert [a.label for a in arms] == ["real (8/head)", "discrete M=2"]
    assert [sorted(r.seed for r in a.runs) for a in arms] == [[0, 1], [0, 1]]
    assert all(not any(o.startswith("seed=") for o in a.overrides) for a in arms)


def test_stats_on_ragged_curves_and_unreached_medians():
    b = band([(np.array([1.0, 2.0, 3.0]), np.array([1.0, 2.0, 3.0])), (np.array([1.0, 2.0]), np.array([3.0, 4.0]))])
    assert b.x.tolist() == [1.0, 2.0, 3.0] and b.mean.tolist() == [2.0, 3.0, 3.0]
    assert b.n.tolist() == [2, 2, 1] and b.alive.tolist() == [2, 2, 1]
    half = stats.t.ppf(0.975, 1) * statistics.stdev([1.0, 3.0]) / math.sqrt(2)
    assert b.hi[0] == pytest.approx(2.0 + half) and math.isnan(b.lo[2])
    s = mean_ci([0.5, 0.7, 0.9])
    assert (s.mean, s.n) == (pytest.approx(0.7), 3)
    assert s.ci == pytest.approx(stats.t.ppf(0.975, 2) * 0.2 / math.sqrt(3))
    assert median_or_none([None, 5, 7]) == 7 and median_or_none([4, None]) is None
    assert median_or_none([3, 5]) == 4 and median_or_none([None, None, 5]) is None
    mask = pareto_mask(np.array([[0.8, 100.0], [0.7, 50.0], [0.6, 60.0], [0.8, 100.0]]), [True, False])
    assert mask.tolist() == [True, True, False, True]


def test_report_help_prints_a_single_percent_sign(capsys):
    from dcomm.report.cli import _parser

    _parser().print_help()
    assert "95% t-CI" in capsys.readouterr().out
