"""Never lose work: checkpoints, resume after SIGKILL, sweep relaunch skip/resume, atomic writes, determinism.

The end-to-end tests run the real ``dcomm`` command as subprocesses (``python -m dcomm.cli``) and
kill them with SIGKILL once a checkpoint exists; the rest runs the task functions in-process.
"""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
from hydra import compose, initialize_config_dir

import dcomm.checkpoint as checkpoint
import dcomm.io as io
import dcomm.tasks.cora as cora
import dcomm.tasks.gridnav as gridnav
from dcomm.cli import CONF_DIR
from dcomm.config import register_schemas, to_objects
from dcomm.io import CsvWriter, write_json
from dcomm.runs import IGNORED, Plan, ResumeError, config_diff, identity, plan_run, supersede

REPO = Path(__file__).resolve().parents[1]
WALL = ("train_seconds", "env_steps_per_s")  # wall-clock fields: the only ones allowed to differ
# Tiny Cora run whose early stopping (patience 3) ends it at epoch 14 < train.epochs, after the kill.
CORA = ["train.epochs=40", "train.patience=3", "model.heads=2", "train.checkpoint_every=5", "train.threads=1",
        "train.log_every=0", "logger=csv"]
GRID = ["task=gridnav", "env.size=4", "env.num_envs=8", "env.max_steps=10", "train.steps_per_update=4",
        "train.env_steps=640", "train.eval_every=64", "train.checkpoint_every=3", "train.threads=1",
        "model.message_size=4", "logger=csv"]


def _env() -> dict[str, str]:
    return {**os.environ, "WANDB_MODE": "disabled", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
            "PYTHONPATH": os.pathsep.join(filter(None, [str(REPO), os.environ.get("PYTHONPATH")]))}


def _cmd(tmp: Path, seed_dir: Path, *args: str) -> list[str]:
    return [sys.executable, "-m", "dcomm.cli", *args, f"data.root={tmp}/data", f"data.seed_dir={seed_dir}"]


def _start(tmp: Path, seed_dir: Path, *args: str) -> subprocess.Popen:
    (tmp / "cwd").mkdir(exist_ok=True)
    return subprocess.Popen(_cmd(tmp, seed_dir, *args), cwd=tmp / "cwd", env=_env(), text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT)


def _finish(proc: subprocess.Popen, timeout: float = 240) -> str:
    out, _ = proc.communicate(timeout=timeout)
    assert proc.returncode == 0, out
    return out


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def _kill_after_checkpoint(proc: subprocess.Popen, find_dir, extra_rows: int = 2, timeout: float = 180) -> Path:
    """SIGKILL ``proc`` once its run dir has a checkpoint and ``extra_rows`` train.csv rows past it."""
    deadline, ckpt_epoch = time.monotonic() + timeout, None
    while time.monotonic() < deadline:
        assert proc.poll() is None, f"finished before it could be killed:\n{proc.communicate()[0]}"
        run = find_dir()
        if run is not None and (run / checkpoint.CHECKPOINT).is_file():
            if ckpt_epoch is None:
                ckpt_epoch = checkpoint.load_checkpoint(run / checkpoint.CHECKPOINT, "cora")["epoch"]
            if len(_rows(run / "train.csv")) >= ckpt_epoch + extra_rows:
                proc.send_signal(signal.SIGKILL)
                proc.communicate(timeout=60)
                assert proc.returncode == -signal.SIGKILL
                return run
        time.sleep(0.01)
    proc.kill()
    proc.communicate()
    raise AssertionError("no checkpoint within the timeout")


def _same_metrics(a: dict, b: dict) -> None:
    assert set(a) == set(b)
    assert {k: v for k, v in a.items() if k not in WALL} == {k: v for k, v in b.items() if k not in WALL}


# -- end to end: SIGKILL, then resume=true -----------------------------------------------------
def test_sigkilled_cora_run_resumes_to_the_uninterrupted_result(tmp_path, seed_dir):
    """Kill a real run after its epoch-5 checkpoint, rerun the same command with resume=true: it
    finds the interrupted timestamped run dir, cuts train.csv back and ends bit-identical."""
    runs = tmp_path / "runs"
    pattern = f"hydra.run.dir='{runs}/${{now:%Y-%m-%d}}/${{now:%H-%M-%S}}_${{hydra.job.override_dirname}}'"
    victim = _start(tmp_path, seed_dir, *CORA, pattern)
    run = _kill_after_checkpoint(victim, lambda: next(iter(runs.glob("*/*")), None))
    killed_rows = len(_rows(run / "train.csv"))
    ckpt_epoch = checkpoint.load_checkpoint(run / checkpoint.CHECKPOINT, "cora")["epoch"]
    assert not (run / "metrics.json").exists()
    assert killed_rows > ckpt_epoch  # rows past the checkpoint that the resume must drop

    resume = _start(tmp_path, seed_dir, *CORA, pattern, "resume=true")
    threads = torch.get_num_threads()
    try:  # meanwhile, on the other core, the uninterrupted reference run of the same config
        cora.run(_objs(tmp_path / "ref", *CORA, f"data.seed_dir={seed_dir}"), tmp_path / "ref", seed=0)
    finally:
        torch.set_num_threads(threads)
    out = _finish(resume)
    assert f"continuing {run}" in out, out
    assert list(runs.glob("*/*")) == [run]  # the new empty run dir is gone

    expected = json.loads((tmp_path / "ref" / "metrics.json").read_text())
    resumed = json.loads((run / "metrics.json").read_text())
    assert expected["epochs_run"] < 40 and expected["epochs_run"] > ckpt_epoch  # early stopping state mattered
    _same_metrics(resumed, expected)
    assert (run / "train.csv").read_text() == (tmp_path / "ref" / "train.csv").read_text()
    for name in ("val_acc", "loss", "final/test_acc"):  # TorchRL CSVLogger: same values at the same steps
        ours = (run / "logs" / "csv" / "scalars" / f"{name}.csv").read_text()
        assert ours == (tmp_path / "ref" / "logs" / "csv" / "scalars" / f"{name}.csv").read_text(), name
    assert not (run / checkpoint.CHECKPOINT).exists()  # finished: metrics.json is the record
    info = json.loads((run / "run_info.json").read_text())
    assert [s["resumed"] for s in info["sessions"]] == [False, True]


def test_resume_true_without_an_interrupted_run_is_one_line(tmp_path, seed_dir):
    proc = subprocess.run(_cmd(tmp_path, seed_dir, *CORA, "resume=true", f"hydra.run.dir={tmp_path}/run"),
                          cwd=tmp_path, env=_env(), capture_output=True, text=True, timeout=180)
    assert proc.returncode == 2, proc.stdout + proc.stderr
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("dcomm: error: resume=true: no interrupted run"), proc.stderr
    assert "Traceback" not in proc.stdout + proc.stderr
    assert not (tmp_path / "run").exists()


def test_sweep_relaunch_skips_finished_jobs_and_resumes_the_interrupted_one(tmp_path, seed_dir):
    sweep = tmp_path / "sweep"
    args = ["-m", "seed=0,1,2", "train.epochs=9", "train.patience=0", "model.heads=2", "train.checkpoint_every=3",
            "train.threads=1", "train.log_every=0", "logger=csv", f"hydra.sweep.dir={sweep}"]
    job = lambda n: next(iter(sweep.glob(f"{n}_*")), None)  # noqa: E731
    _kill_after_checkpoint(_start(tmp_path, seed_dir, *args), lambda: job(2))
    done = {n: (job(n) / "metrics.json").stat().st_mtime_ns for n in (0, 1)}
    assert not (job(2) / "metrics.json").exists()

    out = _finish(_start(tmp_path, seed_dir, *args))
    assert {n: (job(n) / "metrics.json").stat().st_mtime_ns for n in (0, 1)} == done  # not rerun
    assert out.count("skipping") == 2 and f"resuming {job(2)}" in out, out
    assert [int(r["epoch"]) for r in _rows(job(2) / "train.csv")] == list(range(1, 10))
    assert json.loads((job(2) / "metrics.json").read_text())["epochs_run"] == 9
    info = json.loads((job(2) / "run_info.json").read_text())
    assert [s["resumed"] for s in info["sessions"]] == [False, True]
    assert info["group"] == "sweep" and info["job"] == {"name": "cli", "mode": "MULTIRUN", "num": 2}


# -- in-process: the same run, interrupted and resumed ------------------------------------------
def _objs(tmp_path: Path, *overrides: str) -> dict:
    """Compose like the command line; a later override of the same key replaces an earlier one."""
    merged = {o.split("=", 1)[0]: o for o in [f"data.root={tmp_path / 'data'}", *overrides]}
    register_schemas()
    with initialize_config_dir(str(CONF_DIR), version_base="1.3"):
        cfg = compose("config", overrides=list(merged.values()))
    return to_objects(cfg)


def _interrupt(monkeypatch, module, name: str, at_call: int) -> None:
    """Make ``module.name`` raise KeyboardInterrupt (a Ctrl-C) at its ``at_call``-th call."""
    real, calls = getattr(module, name), [0]

    def wrapped(*args, **kwargs):
        calls[0] += 1
        if calls[0] == at_call:
            raise KeyboardInterrupt
        return real(*args, **kwargs)

    monkeypatch.setattr(module, name, wrapped)


def test_gridnav_resume_continues_counters_and_matches_the_uninterrupted_run(tmp_path, monkeypatch):
    objs = _objs(tmp_path, *GRID)
    full = gridnav.run(objs, tmp_path / "full", seed=1)
    _interrupt(monkeypatch, gridnav, "update", at_call=11)  # checkpoints at updates 3, 6, 9
    with pytest.raises(KeyboardInterrupt):
        gridnav.run(objs, tmp_path / "cut", seed=1)
    state = checkpoint.load_checkpoint(tmp_path / "cut" / checkpoint.CHECKPOINT, "gridnav")
    assert (state["loop"]["updates"], state["loop"]["steps"]) == (9, 9 * 32)
    assert [r["env_steps"] for r in _rows(tmp_path / "cut" / "train.csv")] == [str(64 * i) for i in range(1, 6)]
    monkeypatch.undo()

    resumed = gridnav.run(objs, tmp_path / "cut", seed=1, resume=True)
    rows = _rows(tmp_path / "cut" / "train.csv")
    assert [int(r["env_steps"]) for r in rows] == [64 * i for i in range(1, 11)]  # 4 kept, 6 new, no repeats
    assert [int(r["updates"]) for r in rows] == [2 * i for i in range(1, 11)]
    assert (resumed["env_steps"], resumed["updates"]) == (640, 20)
    _same_metrics(resumed, full)  # exact on CPU: env, its generator, episodes in flight, RNG all restored
    drop = lambda rs: [{k: v for k, v in r.items() if k != "seconds"} for r in rs]  # noqa: E731
    assert drop(rows) == drop(_rows(tmp_path / "full" / "train.csv"))


def test_same_seed_gives_identical_metrics_json(tmp_path, seed_dir):
    objs = _objs(tmp_path, *CORA, "train.epochs=4", f"data.seed_dir={seed_dir}")
    a, b = (cora.run(objs, tmp_path / name, seed=3) for name in ("a", "b"))
    _same_metrics(json.loads((tmp_path / "a" / "metrics.json").read_text()),
                  json.loads((tmp_path / "b" / "metrics.json").read_text()))
    g = _objs(tmp_path, *GRID, "train.env_steps=192")
    x, y = (gridnav.run(g, tmp_path / name, seed=5) for name in ("x", "y"))
    _same_metrics(json.loads((tmp_path / "x" / "metrics.json").read_text()),
                  json.loads((tmp_path / "y" / "metrics.json").read_text()))
    assert x["eval_mean_return"] == y["eval_mean_return"]


# -- atomic writes ------------------------------------------------------------------------------
def _fail(*args, **kwargs):
    raise OSError("disk full (simulated)")


def test_interrupted_writes_leave_the_old_file_intact(tmp_path, monkeypatch):
    metrics, ckpt = tmp_path / "metrics.json", tmp_path / checkpoint.CHECKPOINT
    write_json(metrics, {"val_acc": 0.5})
    checkpoint.save_checkpoint(ckpt, {"kind": "cora", "epoch": 5, "w": torch.arange(4.0)})
    before = (metrics.read_bytes(), ckpt.read_bytes())

    monkeypatch.setattr(os, "replace", _fail)  # the rename step fails
    monkeypatch.setattr(Path, "replace", _fail)
    with pytest.raises(OSError, match="simulated"):
        write_json(metrics, {"val_acc": 0.9})
    with pytest.raises(OSError, match="simulated"):
        checkpoint.save_checkpoint(ckpt, {"kind": "cora", "epoch": 10, "w": torch.zeros(4)})
    monkeypatch.undo()

    def torn_save(obj, f, *args, **kwargs):  # the write itself dies half-way
        f.write(b"PK\x03\x04 half a checkpoint")
        raise KeyboardInterrupt

    monkeypatch.setattr(checkpoint.torch, "save", torn_save)
    with pytest.raises(KeyboardInterrupt):
        checkpoint.save_checkpoint(ckpt, {"kind": "cora", "epoch": 15})
    monkeypatch.setattr(io.os, "fsync", lambda fd: _fail())
    with pytest.raises(OSError, match="simulated"):
        write_json(metrics, {"val_acc": 0.9})
    monkeypatch.undo()

    assert (metrics.read_bytes(), ckpt.read_bytes()) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == [checkpoint.CHECKPOINT, "metrics.json"]  # no temporaries
    assert checkpoint.load_checkpoint(ckpt, "cora")["epoch"] == 5
    with pytest.raises(checkpoint.CheckpointError, match="not a version-1 gridnav checkpoint"):
        checkpoint.load_checkpoint(ckpt, "gridnav")


def test_csv_continues_from_the_checkpoint_rows(tmp_path):
    path = tmp_path / "train.csv"
    with CsvWriter(path, ["epoch", "x"]) as w:
        for i in range(1, 6):
            w.write(epoch=i, x=i / 3)
    with CsvWriter(path, ["epoch", "x"], keep_rows=3) as w:
        w.write(epoch=4, x=-1.0)
    assert path.read_bytes() == ("epoch,x\r\n" + "".join(f"{i},{i / 3}\r\n" for i in range(1, 4)) + "4,-1.0\r\n").encode()
    with pytest.raises(ValueError, match="header is not epoch,y"):
        CsvWriter(path, ["epoch", "y"], keep_rows=1).__enter__()
    with pytest.raises(ValueError, match="has 4 rows, the checkpoint expects 9"):
        CsvWriter(path, ["epoch", "x"], keep_rows=9).__enter__()


# -- the skip / resume / rerun rule ---------------------------------------------------------------
def _config(**train) -> dict:
    return {"seed": 0, "resume": None, "logger": {"name": "csv"},
            "train": {"name": "cora", "lr": 0.005, "checkpoint_every": 50, **train}, "data": {"root": "a"}}


def _job_dir(tmp_path: Path, config: dict, *files: str) -> Path:
    run = tmp_path / "0_seed=0"
    run.mkdir()
    write_json(run / "run_info.json", {"config": config, "override_dirname": "seed=0"})
    for name in files:
        (run / name).write_text("x")
    return run


def test_plan_skips_resumes_or_reruns_by_the_stored_config(tmp_path):
    run = _job_dir(tmp_path, _config(), "metrics.json")
    kw = dict(multirun=True, override_dirname="seed=0", run_dir_pattern="x")
    # keys that do not change what a run computes are ignored
    same = {**_config(checkpoint_every=7), "resume": True, "logger": {"name": "wandb"}, "data": {"root": "b"}}
    assert plan_run(run, same, resume=None, **kw).action == "skip"
    rerun = plan_run(run, _config(lr=0.01), resume=None, **kw)
    assert rerun == Plan("fresh", run, "config differs from the stored run in train.lr")
    assert plan_run(run, _config(), resume=False, **kw).action == "fresh"
    (run / "metrics.json").unlink()
    (run / checkpoint.CHECKPOINT).write_text("x")
    assert plan_run(run, _config(), resume=None, **kw).action == "resume"
    (run / "run_info.json").unlink()
    assert plan_run(run, _config(), resume=None, **kw).reason.startswith("no readable run_info.json")
    assert config_diff({"a": {"b": 1, "c": 2}}, {"a": {"b": 1}, "d": 0}) == ["a.c", "d"]
    assert "train" in identity(_config()) and "resume" not in identity(_config()) and "data.root" in IGNORED


def test_single_run_resume_picks_the_newest_matching_interrupted_run(tmp_path):
    root = tmp_path / "runs"
    pattern = f"{root}/${{now:%Y-%m-%d}}/${{now:%H-%M-%S}}_${{hydra.job.override_dirname}}"
    new = root / "d" / "3_seed=0"
    new.mkdir(parents=True)
    older, newer, other = (root / "d" / n for n in ("1_seed=0", "2_seed=0", "2_seed=1"))
    for d, cfg, name in ((older, _config(), "seed=0"), (newer, _config(), "seed=0"), (other, _config(), "seed=1")):
        d.mkdir()
        write_json(d / "run_info.json", {"config": cfg, "override_dirname": name})
        (d / checkpoint.CHECKPOINT).write_text("x")
    os.utime(older / checkpoint.CHECKPOINT, (1, 1))
    kw = dict(multirun=False, override_dirname="seed=0", run_dir_pattern=pattern)
    assert plan_run(new, _config(), resume=True, **kw).run_dir == newer
    assert plan_run(new, _config(), resume=None, **kw) == Plan("fresh", new, "a new run")
    (newer / "metrics.json").write_text("{}")  # finished: not resumable
    assert plan_run(new, _config(), resume=True, **kw).run_dir == older
    with pytest.raises(ResumeError, match="passed over: .*1_seed=0: config differs from the stored run in train.lr"):
        plan_run(new, _config(lr=1.0), resume=True, **kw)


def test_supersede_moves_an_earlier_run_aside(tmp_path):
    run = _job_dir(tmp_path, _config(), "metrics.json", "train.csv")
    dest = supersede(run, "config differs")
    assert sorted(p.name for p in run.iterdir()) == ["superseded"]
    assert sorted(p.name for p in dest.iterdir()) == ["metrics.json", "reason.txt", "run_info.json", "train.csv"]
    assert (dest / "reason.txt").read_text() == "config differs\n"
    assert supersede(run, "again") is None
