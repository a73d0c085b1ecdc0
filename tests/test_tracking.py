"""Tracking: TorchRL loggers (CSV, wandb offline, TensorBoard), run records, telemetry, progress bars."""

from __future__ import annotations

import csv
import json
import os
import struct
import subprocess
import sys
from pathlib import Path

import pytest

import dcomm.tracking as tracking
from dcomm.runner import run as run_cora
from dcomm.tracking import TELEMETRY_OFF, Tracker, disable_telemetry, progress_enabled

TINY = ["train.epochs=3", "train.patience=0", "model.heads=2", "train.threads=1", "train.log_every=0"]


def _no_network() -> list[str]:
    """A command prefix that runs a process in a network namespace with no interfaces, if allowed."""
    for prefix in (["unshare", "-n"], ["unshare", "-rn"]):
        try:
            if subprocess.run([*prefix, "true"], capture_output=True, timeout=10).returncode == 0:
                return prefix
        except (OSError, subprocess.TimeoutExpired):
            pass
    return []


def _wandb_records(path: Path) -> tuple[list[dict[str, str]], list]:
    """History rows and run records of a ``.wandb`` file: a LevelDB-style log of protobuf records."""
    from wandb.proto import wandb_internal_pb2 as pb

    buf, pos, parts, rows, runs = path.read_bytes(), 7, [], [], []  # 7 bytes of W&B file header
    assert buf[:4] == b":W&B"
    while pos + 7 <= len(buf):
        if 32768 - pos % 32768 < 7:  # block trailer
            pos += 32768 - pos % 32768
            continue
        _, length, kind = struct.unpack("<IHB", buf[pos:pos + 7])
        parts.append(buf[pos + 7:pos + 7 + length])
        pos += 7 + length
        if kind in (1, 4):  # a full record, or the last piece of one
            record = pb.Record()
            record.ParseFromString(b"".join(parts))
            parts = []
            if record.WhichOneof("record_type") == "history":
                rows.append({item.key or "/".join(item.nested_key): item.value_json for item in record.history.item})
            elif record.WhichOneof("record_type") == "run":
                runs.append(record.run)
    return rows, runs


def _csv_scalars(run: Path, name: str) -> list[tuple[int, float]]:
    text = (run / "logs" / "csv" / "scalars" / f"{name}.csv").read_text()
    return [(int(s), float(v)) for s, v in (line.split(",") for line in text.splitlines())]


@pytest.mark.slow  # wandb's own service process; make test checks the loggers' scalars in-process (csv, tensorboard)
# and the wandb logger built in-process (test_wandb_mode_from_the_environment_wins)
def test_wandb_offline_run_without_network_logs_every_scalar(tmp_path, seed_dir, cli_env):
    prefix = _no_network()
    env = {**cli_env, "WANDB_MODE": "offline", "HTTPS_PROXY": "http://127.0.0.1:9", "HTTP_PROXY": "http://127.0.0.1:9",
           "WANDB_BASE_URL": "http://127.0.0.1:9"}
    for key in (*TELEMETRY_OFF, "CI"):
        env.pop(key, None)
    sweep = tmp_path / "my_sweep"  # a one-job sweep: its runs share the wandb group "my_sweep"
    proc = subprocess.run([*prefix, sys.executable, "-m", "dcomm.cli", "-m", "seed=0", *TINY, "logger=wandb",
                           "progress=false", f"data.seed_dir={seed_dir}", f"data.root={tmp_path}/data",
                           f"hydra.sweep.dir={sweep}"],
                          cwd=tmp_path, env=env, capture_output=True, text=True, timeout=240)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    (run,) = sweep.glob("0_*")
    (offline,) = (run / "logs" / "wandb").glob("offline-run-*")  # under the run dir, one folder
    (log_file,) = offline.glob("run-*.wandb")
    history, runs = _wandb_records(log_file)
    assert {r.run_group for r in runs} == {"my_sweep"} and {r.project for r in runs} == {"dcomm"}
    rows = [r for r in history if "val_acc" in r]
    epochs = list(csv.DictReader((run / "train.csv").open(newline="")))
    assert [int(r["step"]) for r in rows] == [1, 2, 3]
    assert [float(r["val_acc"]) for r in rows] == [float(e["val_acc"]) for e in epochs]
    # TorchRL's CSVLogger beside it: the same values at the same steps
    assert _csv_scalars(run, "val_acc") == [(int(e["epoch"]), float(e["val_acc"])) for e in epochs]
    assert _csv_scalars(run, "final/test_acc") == [(3, json.loads((run / "metrics.json").read_text())["test_acc"])]

    info = json.loads((run / "run_info.json").read_text())
    assert info["config"]["train"]["epochs"] == 3 and info["config"]["logger"]["mode"] == "offline"
    assert info["group"] == "my_sweep" and info["override_dirname"] in run.name
    assert info["packages"]["torch"].startswith("2.") and info["packages"]["torchrl"]
    assert len(info["git"]["commit"]) == 40 and isinstance(info["git"]["dirty"], bool)
    session = info["sessions"][0]
    # telemetry off, set by the CLI (the test removed these variables from the child's environment)
    assert {k: session["env"].get(k) for k in (*TELEMETRY_OFF, "WANDB_MODE")} == {**TELEMETRY_OFF, "WANDB_MODE": "offline"}
    hparams = (run / "logs" / "csv" / "texts" / "hparams0.txt").read_text()
    assert f"git.commit: {info['git']['commit']}" in hparams and "config.train.epochs: 3" in hparams


@pytest.fixture
def objs(compose, seed_dir):
    return lambda *overrides: compose(*TINY, f"data.seed_dir={seed_dir}", *overrides)


def test_tensorboard_logger_writes_the_epochs(tmp_path, objs):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    metrics = run_cora(objs("logger=tensorboard"), tmp_path / "r", seed=0, info={"group": "g", "config": {"a": 1}})
    acc = EventAccumulator(str(tmp_path / "r" / "logs" / "tensorboard"))
    acc.Reload()
    events = acc.Scalars("val_acc")
    epochs = list(csv.DictReader((tmp_path / "r" / "train.csv").open(newline="")))
    assert [e.step for e in events] == [1, 2, 3]
    assert [e.value for e in events] == pytest.approx([float(r["val_acc"]) for r in epochs], abs=1e-7)
    assert acc.Scalars("final/test_acc")[0].value == pytest.approx(metrics["test_acc"], abs=1e-7)


def test_tracker_resume_rewinds_the_csv_logs_to_the_checkpoint(tmp_path):
    with Tracker(None, tmp_path) as t:
        for step in (1, 2, 3):
            t.log({"x": step / 10, "note": "text is not a scalar"}, step=step)
        state = t.state_dict()
        t.log({"x": 0.4}, step=4)
        t.log({"y": 1.0}, step=4)  # a scalar first seen after the checkpoint
    with Tracker(None, tmp_path, state=state) as t:
        assert _csv_scalars(tmp_path, "x") == [(1, 0.1), (2, 0.2), (3, 0.3)]
        assert not (tmp_path / "logs" / "csv" / "scalars" / "y.csv").exists()
        t.log({"x": 0.5}, step=4)
    assert _csv_scalars(tmp_path, "x") == [(1, 0.1), (2, 0.2), (3, 0.3), (4, 0.5)]
    assert sorted(p.name for p in (tmp_path / "logs" / "csv" / "scalars").iterdir()) == ["x.csv"]


def test_telemetry_variables_are_set_only_where_unset(monkeypatch):
    for key in TELEMETRY_OFF:
        monkeypatch.delenv(key, raising=False)
    monkeypatch.setenv("DO_NOT_TRACK", "0")  # the user's explicit choice stays
    assert disable_telemetry() == {**TELEMETRY_OFF, "DO_NOT_TRACK": "0"}
    assert os.environ["RAY_USAGE_STATS_ENABLED"] == "0" and os.environ["WANDB_ERROR_REPORTING"] == "false"


def test_wandb_mode_from_the_environment_wins(monkeypatch, tmp_path):
    cfg = tracking.WandbLoggerConfig("wandb", "online", "dcomm", None, None, [])
    monkeypatch.setenv("WANDB_MODE", "disabled")
    logger = cfg.build(tmp_path, "r", {"group": "sweep"}, None)
    try:
        assert os.environ["WANDB_MODE"] == "disabled" and logger.experiment.disabled
    finally:
        logger.shutdown()
    with pytest.raises(ValueError, match="logger.mode must be one of offline, online, disabled; got 'cloud'"):
        tracking.WandbLoggerConfig("wandb", "cloud", "dcomm", None, None, [])


def test_progress_bar_shows_the_key_metric_unless_ci(tmp_path, objs, capsys, monkeypatch):
    monkeypatch.setenv("CI", "true")
    assert not progress_enabled(None) and progress_enabled(True)
    monkeypatch.setenv("CI", "0")
    assert progress_enabled(None) == sys.stderr.isatty()
    assert not progress_enabled(False)
    monkeypatch.setenv("CI", "1")
    run_cora(objs("logger=csv"), tmp_path / "quiet", seed=0)
    assert "epoch" not in capsys.readouterr().err
    metrics = run_cora(objs("logger=csv"), tmp_path / "shown", seed=0, progress=True)
    err = capsys.readouterr().err
    assert "3/3" in err and f"best={metrics['val_acc']:.4g}" in err, err
