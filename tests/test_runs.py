"""The skip / resume / rerun rule of run directories (``dcomm.runs``): ``plan_run``, the newest
interrupted run for ``resume=true``, ``supersede``, a run's identity; ``resume=true`` with nothing to
continue is one line from the CLI. (The sweep relaunch end to end is in test_runner.py.)"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from dcomm.checkpoint import CHECKPOINT
from dcomm.io import write_json
from dcomm.runs import IGNORED, Plan, ResumeError, config_diff, identity, plan_run, search_root, supersede, sweep_group


def test_resume_true_without_an_interrupted_run_is_one_line(tmp_path, seed_dir, dcomm_main, assert_one_line_error):
    """In-process (dcomm.cli.main): the error comes from inside Hydra's job, after the run dir was made."""
    proc = dcomm_main("train.epochs=40", "train.patience=3", "model.heads=2", "train.threads=1", "logger=csv",
                      "resume=true", f"data.seed_dir={seed_dir}")
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert_one_line_error(proc, "resume=true: no interrupted run")
    assert not (tmp_path / "run").exists()  # the run dir this launch made is removed again
    assert list((tmp_path / "cwd").iterdir()) == []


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
    (run / CHECKPOINT).write_text("x")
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
        (d / CHECKPOINT).write_text("x")
    os.utime(older / CHECKPOINT, (1, 1))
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


def test_identity_drops_the_keys_that_do_not_change_results():
    a = {**_config(), "resume": True, "progress": False, "objectives": ["val_acc"]}
    b = {**_config(checkpoint_every=1, log_every=9), "logger": {"name": "wandb", "mode": "online"},
         "data": {"root": "elsewhere", "seed_dir": "x", "verify": False}}
    assert identity(a) == identity(b)
    assert config_diff(identity(a), identity({**_config(), "seed": 1})) == ["seed"]
    assert {"resume", "progress", "logger", "objectives", "train.checkpoint_every", "train.log_every",
            "data.root", "data.seed_dir", "data.verify"} == set(IGNORED)


def test_search_root_and_sweep_group():
    assert search_root("outputs/runs/${now:%Y-%m-%d}/${now:%H-%M-%S}_x") == (Path("outputs/runs"), 2)
    assert search_root("/abs/run") == (None, 0)
    assert sweep_group("outputs/sweeps/cora_levels") == "cora_levels"
    assert sweep_group("outputs/sweeps/2026-01-02/10-11-12") == "2026-01-02_10-11-12"


def test_identity_drops_what_a_group_names_irrelevant():
    """A key added later with a default that changes nothing (its config's ``irrelevant_keys``) does not
    make earlier runs another config: a relaunched sweep skips them."""
    loss = {"name": "length", "lam": 0.0, "delay": 0, "ramp": 0}
    before, after = {**_config(), "loss": loss}, {**_config(), "loss": {**loss, "rate": 0.0, "delay": 100}}
    assert identity(before) == identity(after)
    assert config_diff(identity(before), identity({**after, "loss": {**loss, "rate": 0.1}})) == \
        ["loss.delay", "loss.ramp", "loss.rate"]
