"""The run lifecycle (``dcomm.runner.Experiment``): checkpoints, resume after a Ctrl-C or a SIGKILL,
determinism, and what a finished run leaves (``metrics.json``, ``model.pt``, no checkpoint).

A toy task (registered for one test at a time) checks the runner's mechanics in milliseconds; the real
tasks check that their state really continues (gridnav: env, its generator, episodes in flight); two
end-to-end tests run the real ``dcomm`` command as a subprocess and kill it with SIGKILL once a
checkpoint exists.
"""

from __future__ import annotations

import csv
import json
import signal
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
import torch

import dcomm.checkpoint as checkpoint
import dcomm.tasks.gridnav.task as gridnav_task
from dcomm.checkpoint import CHECKPOINT, MODEL_FILE, CheckpointError, load_checkpoint, save_checkpoint
from dcomm.registry import TASKS, Entry
from dcomm.runner import Experiment, run, summary
from dcomm.tasks.base import Task

WALL = ("train_seconds", "env_steps_per_s")  # wall-clock fields: the only ones allowed to differ
# Tiny Cora run whose early stopping (patience 3) ends it at epoch 15 < train.epochs, after the kill (at the
# default lr, 0.005, it ran 35 epochs).
CORA = ["train.epochs=40", "train.patience=3", "train.lr=0.02", "model.heads=2", "train.checkpoint_every=5",
        "train.threads=1", "train.log_every=0", "logger=csv"]
GRID = ["task=gridnav", "env.size=4", "env.num_envs=8", "env.max_steps=10", "train.steps_per_update=4",
        "train.env_steps=640", "train.eval_every=64", "train.checkpoint_every=3", "train.threads=1",
        "model.message_size=4", "logger=csv"]


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def _same_metrics(a: dict, b: dict) -> None:
    assert set(a) == set(b)
    assert {k: v for k, v in a.items() if k not in WALL} == {k: v for k, v in b.items() if k not in WALL}


# -- the runner's mechanics, on a toy task -------------------------------------------------------------
@dataclass
class ToyConfig:
    name: str = "toy"
    steps: int = 10


@dataclass
class ToyTrain:
    name: str = "toy"
    threads: int = 0
    checkpoint_every: int = 3


class ToyTask(Task):
    """A random walk: one torch.randn per iteration (so the global generator must be restored), a row
    every other iteration."""

    fields = ["step", "x"]
    step_key = "step"
    summary_keys = ("x",)
    registry_name = "toy"
    calls: list[str] = []

    def __init__(self, cfg: ToyConfig) -> None:
        self.cfg, self.step, self.x = cfg, 0, 0.0

    @classmethod
    def from_config(cls, objs, seed):
        cls.calls.append(f"build {seed}")
        return cls(objs["task"])

    iteration = property(lambda self: self.step)
    position = property(lambda self: self.step)
    total = property(lambda self: self.cfg.steps)
    finished = property(lambda self: self.step >= self.cfg.steps)

    def train_iteration(self):
        self.step += 1
        self.x += float(torch.randn(()))
        return {"step": self.step, "x": self.x} if self.step % 2 == 0 else None

    def final_metrics(self):
        return {"x": self.x, "steps": self.step}

    def state_dict(self):
        return {"step": self.step, "x": self.x}

    def load_state_dict(self, state):
        if set(state) != {"step", "x"}:
            raise KeyError("not a toy state")
        self.step, self.x = state["step"], state["x"]

    def model_state(self):
        return {"model": {"x": self.x}, "channel": {}}


@pytest.fixture
def toy(monkeypatch):
    monkeypatch.setitem(TASKS.entries, "toy", Entry("toy", ToyTask, ToyConfig))  # for this test only
    ToyTask.calls = []
    return lambda **train: {"task": ToyConfig(), "train": ToyTrain(**train)}


def test_runner_writes_rows_metrics_and_model_and_removes_the_checkpoint(tmp_path, toy):
    objs = toy()
    metrics = run(objs, tmp_path / "r", seed=4)
    assert ToyTask.calls == ["build 4"]
    assert [r["step"] for r in _rows(tmp_path / "r" / "train.csv")] == ["2", "4", "6", "8", "10"]
    saved = json.loads((tmp_path / "r" / "metrics.json").read_text())
    assert saved == metrics
    assert metrics["task"] == "toy" and metrics["seed"] == 4 and metrics["steps"] == 10
    assert metrics["train_seconds"] > 0 and "channel_label" not in metrics  # a task without a channel
    assert metrics["config"] == {"task": {"name": "toy", "steps": 10}, "train": {"name": "toy"}}  # no run keys
    torch.manual_seed(4)  # the runner seeds torch before it builds the task
    x = 0.0
    for _ in range(10):
        x += float(torch.randn(()))
    assert metrics["x"] == x
    model = load_checkpoint(tmp_path / "r" / MODEL_FILE, "toy")
    assert model == {"version": checkpoint.VERSION, "kind": "toy", "model": {"x": metrics["x"]}, "channel": {}}
    assert not (tmp_path / "r" / CHECKPOINT).exists()
    assert summary("toy", metrics) == f"x={metrics['x']:.4g}"


def test_runner_checkpoints_every_n_iterations_and_resumes_exactly(tmp_path, toy, monkeypatch, interrupt):
    objs = toy(checkpoint_every=3)
    whole = run(objs, tmp_path / "whole", seed=1)
    saved: list[dict[str, Any]] = []
    real_save = checkpoint.save_checkpoint

    def spy(path, state):
        if Path(path).name == CHECKPOINT:
            saved.append(state)
        real_save(path, state)

    monkeypatch.setattr("dcomm.runner.save_checkpoint", spy)
    interrupt(ToyTask, "train_iteration", at_call=8)
    with pytest.raises(KeyboardInterrupt):
        run(objs, tmp_path / "cut", seed=1)
    assert [s["task"]["step"] for s in saved] == [3, 6]  # every 3 iterations, none after the last one
    state = load_checkpoint(tmp_path / "cut" / CHECKPOINT, "toy")
    assert set(state) == {"version", "kind", "task", "rng", "tracker", "rows", "seconds"}
    assert (state["version"], state["kind"], state["task"]["step"], state["rows"]) == (2, "toy", 6, 3)
    assert len(_rows(tmp_path / "cut" / "train.csv")) == 3  # row 8 was never written (killed in step 8)
    monkeypatch.undo()
    monkeypatch.setitem(TASKS.entries, "toy", Entry("toy", ToyTask, ToyConfig))
    resumed = run(objs, tmp_path / "cut", seed=1, resume=True)
    _same_metrics(resumed, whole)
    assert (tmp_path / "cut" / "train.csv").read_text() == (tmp_path / "whole" / "train.csv").read_text()
    assert resumed["train_seconds"] >= state["seconds"]  # the clock continues the first session's time


def test_resume_without_a_checkpoint_starts_fresh_and_a_foreign_one_is_refused(tmp_path, toy):
    objs = toy(checkpoint_every=0)
    fresh = run(objs, tmp_path / "a", seed=2, resume=True)  # nothing to resume: a fresh run
    assert fresh["steps"] == 10
    save_checkpoint(tmp_path / "b" / CHECKPOINT, {"kind": "cora", "task": {}})
    with pytest.raises(CheckpointError, match="not a version-2 toy checkpoint \\(found 'cora'\\)"):
        run(objs, tmp_path / "b", seed=2, resume=True)
    save_checkpoint(tmp_path / "c" / CHECKPOINT, {"kind": "toy", "task": {"epoch": 3}, "rng": None})
    with pytest.raises(CheckpointError, match="does not fit this run \\(KeyError"):
        run(objs, tmp_path / "c", seed=2, resume=True)


def test_experiment_is_run_without_creating_the_dir(tmp_path, toy):
    (tmp_path / "exp").mkdir()
    metrics = Experiment(toy(), tmp_path / "exp", seed=0, progress=False).run()
    assert (tmp_path / "exp" / "metrics.json").is_file() and metrics["steps"] == 10


# -- the real tasks: the same run, interrupted and resumed -------------------------------------------
def test_gridnav_resume_continues_counters_and_matches_the_uninterrupted_run(tmp_path, monkeypatch, compose, interrupt):
    """Also with channel.seed: the shared-noise position (channel.get_state) is in the checkpoint."""
    objs = compose(*GRID, "channel.seed=4")
    full = run(objs, tmp_path / "full", seed=1)
    interrupt(gridnav_task, "update", at_call=11)  # checkpoints at updates 3, 6, 9
    with pytest.raises(KeyboardInterrupt):
        run(objs, tmp_path / "cut", seed=1)
    state = load_checkpoint(tmp_path / "cut" / CHECKPOINT, "gridnav")
    assert (state["task"]["loop"]["updates"], state["task"]["loop"]["steps"]) == (9, 9 * 32)
    assert state["task"]["channel"]["noise_step"] >= 9 * 4  # one dither per collected step
    assert [r["env_steps"] for r in _rows(tmp_path / "cut" / "train.csv")] == [str(64 * i) for i in range(1, 6)]
    monkeypatch.undo()

    resumed = run(objs, tmp_path / "cut", seed=1, resume=True)
    rows = _rows(tmp_path / "cut" / "train.csv")
    assert [int(r["env_steps"]) for r in rows] == [64 * i for i in range(1, 11)]  # 4 kept, 6 new, no repeats
    assert [int(r["updates"]) for r in rows] == [2 * i for i in range(1, 11)]
    assert (resumed["env_steps"], resumed["updates"]) == (640, 20)
    _same_metrics(resumed, full)  # exact on CPU: env, its generator, episodes in flight, RNG all restored
    drop = lambda rs: [{k: v for k, v in r.items() if k != "seconds"} for r in rs]  # noqa: E731
    assert drop(rows) == drop(_rows(tmp_path / "full" / "train.csv"))
    assert load_checkpoint(tmp_path / "cut" / MODEL_FILE, "gridnav")["channel"] == \
        load_checkpoint(tmp_path / "full" / MODEL_FILE, "gridnav")["channel"]


def test_cora_resume_continues_early_stopping(tmp_path, monkeypatch, compose, seed_dir, interrupt):
    """Interrupted after the epoch-5 checkpoint and resumed, a Cora run ends exactly as an uninterrupted
    one: its early-stopping state (patience 3 ends it before train.epochs) is in the checkpoint."""
    import dcomm.tasks.cora.task as cora_task

    objs = compose(*CORA, f"data.seed_dir={seed_dir}")
    full = run(objs, tmp_path / "full", seed=0)
    interrupt(cora_task, "train_epoch", at_call=8)
    with pytest.raises(KeyboardInterrupt):
        run(objs, tmp_path / "cut", seed=0)
    state = load_checkpoint(tmp_path / "cut" / CHECKPOINT, "cora")
    assert state["task"]["epoch"] == 5 and state["task"]["stopper"][1] > 0  # (wait, best val acc, best val loss)
    assert len(_rows(tmp_path / "cut" / "train.csv")) == 7  # rows past the checkpoint, dropped on resume
    monkeypatch.undo()
    resumed = run(objs, tmp_path / "cut", seed=0, resume=True)
    assert 5 < full["epochs_run"] < 40  # early stopping state mattered
    _same_metrics(resumed, full)
    assert (tmp_path / "cut" / "train.csv").read_text() == (tmp_path / "full" / "train.csv").read_text()
    for name in ("val_acc", "loss", "final/test_acc"):  # TorchRL CSVLogger: same values at the same steps
        ours = (tmp_path / "cut" / "logs" / "csv" / "scalars" / f"{name}.csv").read_text()
        assert ours == (tmp_path / "full" / "logs" / "csv" / "scalars" / f"{name}.csv").read_text(), name


@pytest.mark.slow  # make test: two runs of one seed agree in every metrics.json key but the wall-clock ones in
# test_cora_resume_continues_early_stopping and test_gridnav_resume_continues_counters_and_matches_the_uninterrupted_run
# (the uninterrupted run and the interrupted one), and tests/tasks/test_cora.py::test_same_seed_gives_identical_metrics
def test_same_seed_gives_identical_metrics_json(tmp_path, seed_dir, compose):
    objs = compose(*CORA, "train.epochs=4", f"data.seed_dir={seed_dir}")
    a, b = (run(objs, tmp_path / name, seed=3) for name in ("a", "b"))
    _same_metrics(json.loads((tmp_path / "a" / "metrics.json").read_text()),
                  json.loads((tmp_path / "b" / "metrics.json").read_text()))
    g = compose(*GRID, "train.env_steps=192")
    x, y = (run(g, tmp_path / name, seed=5) for name in ("x", "y"))
    _same_metrics(json.loads((tmp_path / "x" / "metrics.json").read_text()),
                  json.loads((tmp_path / "y" / "metrics.json").read_text()))
    assert x["eval_mean_return"] == y["eval_mean_return"]


def test_metrics_json_records_the_channel_label_and_the_effective_config(tmp_path, compose):
    g = compose(*GRID, "train.env_steps=64", "channel=gumbel", "channel.levels=4", "loss.delay=7")
    m = run(g, tmp_path / "g", seed=0)
    assert m["channel"] == "gumbel" and m["levels"] == 4 and m["channel_label"] == "Gumbel M=4"
    config = m["config"]
    assert set(config) == {"channel", "loss", "model", "train", "env", "task"}  # no data, no logger
    assert config["channel"] == {"name": "gumbel", "levels": 4, "temperature": 1.0}
    assert config["loss"] == {"name": "length", "lam": 0.0}  # the schedule changes nothing at lam 0
    assert "threads" not in config["train"] and "checkpoint_every" not in config["train"]
    assert config["train"]["env_steps"] == 64 and config["env"]["size"] == 4
    assert json.loads((tmp_path / "g" / "metrics.json").read_text())["config"] == config
    model = load_checkpoint(tmp_path / "g" / MODEL_FILE, "gridnav")
    assert set(model) == {"version", "kind", "model", "channel"} and model["channel"] == {}


# -- end to end: SIGKILL, then resume -------------------------------------------------------------------
def _cmd(dcomm_cmd, tmp: Path, seed_dir: Path, *args: str) -> list[str]:
    return dcomm_cmd(*args, f"data.root={tmp}/data", f"data.seed_dir={seed_dir}")


def _start(cmd: list[str], tmp: Path, env: dict) -> subprocess.Popen:
    (tmp / "cwd").mkdir(exist_ok=True)
    return subprocess.Popen(cmd, cwd=tmp / "cwd", env=env, text=True, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT)


def _finish(proc: subprocess.Popen, timeout: float = 240) -> str:
    out, _ = proc.communicate(timeout=timeout)
    assert proc.returncode == 0, out
    return out


def _kill_after_checkpoint(proc: subprocess.Popen, find_dir, extra_rows: int = 2, timeout: float = 180) -> Path:
    """SIGKILL ``proc`` once its run dir has a checkpoint and ``extra_rows`` train.csv rows past it."""
    deadline, ckpt_epoch = time.monotonic() + timeout, None
    while time.monotonic() < deadline:
        assert proc.poll() is None, f"finished before it could be killed:\n{proc.communicate()[0]}"
        run_dir = find_dir()
        if run_dir is not None and (run_dir / CHECKPOINT).is_file():
            if ckpt_epoch is None:
                ckpt_epoch = load_checkpoint(run_dir / CHECKPOINT, "cora")["task"]["epoch"]
            if len(_rows(run_dir / "train.csv")) >= ckpt_epoch + extra_rows:
                proc.send_signal(signal.SIGKILL)
                proc.communicate(timeout=60)
                assert proc.returncode == -signal.SIGKILL
                return run_dir
        time.sleep(0.01)
    proc.kill()
    proc.communicate()
    raise AssertionError("no checkpoint within the timeout")


@pytest.mark.slow  # ~20 s; each part has a default-suite test: SIGKILL and the CLI's resume (the sweep relaunch
# below), a bit-identical resume with early stopping and the CSV logs (in-process above), finding the newest
# interrupted run of a single-run pattern (test_runs.py)
def test_sigkilled_cora_run_resumes_to_the_uninterrupted_result(tmp_path, seed_dir, compose, dcomm_cmd, cli_env):
    """Kill a real run after its epoch-5 checkpoint, rerun the same command with resume=true: it
    finds the interrupted timestamped run dir, cuts train.csv back and ends bit-identical."""
    runs = tmp_path / "runs"
    pattern = f"hydra.run.dir='{runs}/${{now:%Y-%m-%d}}/${{now:%H-%M-%S}}_${{hydra.job.override_dirname}}'"
    victim = _start(_cmd(dcomm_cmd, tmp_path, seed_dir, *CORA, pattern), tmp_path, cli_env)
    run_dir = _kill_after_checkpoint(victim, lambda: next(iter(runs.glob("*/*")), None))
    killed_rows = len(_rows(run_dir / "train.csv"))
    ckpt_epoch = load_checkpoint(run_dir / CHECKPOINT, "cora")["task"]["epoch"]
    assert not (run_dir / "metrics.json").exists()
    assert killed_rows > ckpt_epoch  # rows past the checkpoint that the resume must drop

    resume = _start(_cmd(dcomm_cmd, tmp_path, seed_dir, *CORA, pattern, "resume=true"), tmp_path, cli_env)
    threads = torch.get_num_threads()
    try:  # meanwhile, on the other core, the uninterrupted reference run of the same config
        run(compose(*CORA, f"data.seed_dir={seed_dir}"), tmp_path / "ref", seed=0)
    finally:
        torch.set_num_threads(threads)
    out = _finish(resume)
    assert f"continuing {run_dir}" in out, out
    assert list(runs.glob("*/*")) == [run_dir]  # the new empty run dir is gone

    expected = json.loads((tmp_path / "ref" / "metrics.json").read_text())
    resumed = json.loads((run_dir / "metrics.json").read_text())
    assert expected["epochs_run"] < 40 and expected["epochs_run"] > ckpt_epoch  # early stopping state mattered
    _same_metrics(resumed, expected)
    assert (run_dir / "train.csv").read_text() == (tmp_path / "ref" / "train.csv").read_text()
    for name in ("val_acc", "loss", "final/test_acc"):  # TorchRL CSVLogger: same values at the same steps
        ours = (run_dir / "logs" / "csv" / "scalars" / f"{name}.csv").read_text()
        assert ours == (tmp_path / "ref" / "logs" / "csv" / "scalars" / f"{name}.csv").read_text(), name
    assert not (run_dir / CHECKPOINT).exists()  # finished: metrics.json is the record
    info = json.loads((run_dir / "run_info.json").read_text())
    assert [s["resumed"] for s in info["sessions"]] == [False, True]


def test_sweep_relaunch_skips_finished_jobs_and_resumes_the_interrupted_one(tmp_path, seed_dir, dcomm_cmd, cli_env,
                                                                            dcomm_main):
    """The real command SIGKILLed in job 1 (job 0 finished); the relaunch (in-process: dcomm.cli.main, the
    same code as the command) skips job 0 and resumes job 1."""
    sweep = tmp_path / "sweep"
    args = ["-m", "seed=0,1", "train.epochs=9", "train.patience=0", "model.heads=2", "train.checkpoint_every=3",
            "train.threads=1", "train.log_every=0", "logger=csv", f"hydra.sweep.dir={sweep}"]
    job = lambda n: next(iter(sweep.glob(f"{n}_*")), None)  # noqa: E731
    _kill_after_checkpoint(_start(_cmd(dcomm_cmd, tmp_path, seed_dir, *args), tmp_path, cli_env), lambda: job(1))
    done = (job(0) / "metrics.json").stat().st_mtime_ns
    assert not (job(1) / "metrics.json").exists()

    relaunch = dcomm_main(*args, f"data.root={tmp_path}/data", f"data.seed_dir={seed_dir}", run_dir=False)
    out = relaunch.stdout + relaunch.stderr
    assert relaunch.returncode == 0, out
    assert (job(0) / "metrics.json").stat().st_mtime_ns == done  # not rerun
    assert out.count("skipping") == 1 and f"resuming {job(1)}" in out, out
    assert [int(r["epoch"]) for r in _rows(job(1) / "train.csv")] == list(range(1, 10))
    assert json.loads((job(1) / "metrics.json").read_text())["epochs_run"] == 9
    info = json.loads((job(1) / "run_info.json").read_text())
    assert [s["resumed"] for s in info["sessions"]] == [False, True]
    assert info["group"] == "sweep" and info["job"] == {"name": "cli", "mode": "MULTIRUN", "num": 1}
