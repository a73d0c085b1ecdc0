"""The ``dcomm`` command: one-line errors, a tiny run, a sweep pre-flight.

A mistake in the command line, config or data is one stderr line (``dcomm: error: ...``), a non-zero
exit code and nothing written. Most cases, and the tiny run, call :func:`dcomm.cli.main` in-process (the
same entry point, a fraction of a second each); a few run the real command as a subprocess (imports,
interpreter and stderr as a user sees them: a few seconds each). Whole runs of the real command as a
subprocess: test_tracking.py (wandb offline, no network), test_launchers.py (joblib), test_runner.py (SIGKILL).
"""

from __future__ import annotations

import csv
import json
import shutil

import pytest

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
def test_bad_value_is_one_line(tmp_path, dcomm_main, assert_one_line_error, assert_nothing_written, override,
                               needles):
    proc = dcomm_main(override)
    assert proc.returncode == 2
    assert_one_line_error(proc, *needles)
    assert_nothing_written(tmp_path)


def test_bad_value_is_one_line_from_the_real_command(tmp_path, dcomm, assert_one_line_error, assert_nothing_written):
    proc = dcomm("channel.levels=1")
    assert proc.returncode == 2
    line = assert_one_line_error(proc, "channel.levels", ">= 2", "got 1")
    assert line == "dcomm: error: channel.levels must be an integer >= 2, got 1"
    assert_nothing_written(tmp_path)


def test_unknown_channel_lists_allowed_options(tmp_path, dcomm_main, assert_one_line_error, assert_nothing_written):
    proc = dcomm_main("channel=nope")
    line = assert_one_line_error(proc, "channel", "nope")
    allowed = line.split("allowed", 1)[1]
    for option in ("real", "discrete", "gumbel", "bernoulli", "none"):
        assert option in allowed, line
    assert "_schema" not in line, line
    assert "provider=" not in line and "path=" not in line, line
    assert_nothing_written(tmp_path)


def test_missing_seed_dir_is_one_line(tmp_path, dcomm_main, assert_one_line_error, assert_nothing_written):
    proc = dcomm_main("data.seed_dir=/nonexistent")
    assert_one_line_error(proc, "data.seed_dir", "/nonexistent", "Cora/raw")
    assert_nothing_written(tmp_path)


def test_corrupt_seed_file_is_one_line(tmp_path, seed_dir, dcomm_main, assert_one_line_error,
                                      assert_nothing_written):
    seed = tmp_path / "seed"
    (seed / "Cora" / "raw").mkdir(parents=True)
    shutil.copyfile(seed_dir / "Cora.sha256", seed / "Cora.sha256")
    for src in (seed_dir / "Cora" / "raw").iterdir():
        shutil.copyfile(src, seed / "Cora" / "raw" / src.name)
    bad = seed / "Cora" / "raw" / "ind.cora.x"
    buf = bytearray(bad.read_bytes())
    buf[100] ^= 0xFF
    bad.write_bytes(bytes(buf))

    proc = dcomm_main(f"data.seed_dir={seed}")
    assert_one_line_error(proc, "ind.cora.x", "sha256 mismatch")
    assert_nothing_written(tmp_path)


def test_sweep_with_one_bad_variant_fails_before_any_job(tmp_path, dcomm_main, assert_one_line_error,
                                                        assert_nothing_written):
    proc = dcomm_main("-m", "channel.levels=4,1", "train.epochs=1", f"hydra.sweep.dir={tmp_path}/sweep", run_dir=False)
    assert proc.returncode == 2
    assert_one_line_error(proc, "channel.levels", ">= 2", "got 1")
    assert_nothing_written(tmp_path)


def test_plugin_that_does_not_import_is_one_line(tmp_path, dcomm_main, monkeypatch, assert_one_line_error,
                                                 assert_nothing_written):
    monkeypatch.setenv("DCOMM_PLUGINS", "no_such_dcomm_plugin_module")
    proc = dcomm_main()
    assert proc.returncode == 2
    assert_one_line_error(proc, "dcomm plugin 'no_such_dcomm_plugin_module'", "DCOMM_PLUGINS")
    assert_nothing_written(tmp_path)


# -- a tiny successful run ---------------------------------------------------------------------
def test_tiny_run_writes_metrics_and_train_csv(tmp_path, seed_dir, dcomm_main):
    proc = dcomm_main("train.epochs=3", "channel=discrete", "channel.levels=4", "model.heads=2",
                      f"data.seed_dir={seed_dir}")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "Traceback" not in proc.stdout + proc.stderr
    run = tmp_path / "run"

    metrics = json.loads((run / "metrics.json").read_text())
    for key in ("val_acc", "test_acc"):
        assert 0.0 <= metrics[key] <= 1.0, (key, metrics[key])
    for key in ("expected_bits_per_edge", "payload_bits_per_edge", "framed_bits_per_edge"):
        assert metrics[key] > 0, (key, metrics[key])
    assert metrics["framed_bits_per_edge"] >= metrics["payload_bits_per_edge"]
    assert metrics["channel"] == "discrete" and metrics["levels"] == 4
    assert metrics["channel_label"] == "M=4" and metrics["config"]["channel"]["levels"] == 4

    with (run / "train.csv").open(newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 3
    assert [int(r["epoch"]) for r in rows] == [1, 2, 3]
    assert (run / "model.pt").is_file() and not (run / "checkpoint.pt").exists()


def test_preflight_processes_the_dataset_once_for_a_sweep_only(tmp_path, seed_dir):
    """Parallel sweep jobs must find Cora processed already (no two workers writing it at once)."""
    from dcomm.cli import preflight

    single, sweep = tmp_path / "single", tmp_path / "sweep"
    preflight([f"data.root={single}", f"data.seed_dir={seed_dir}"])
    assert (single / "Cora" / "raw").is_dir() and not (single / "Cora" / "processed").exists()
    preflight(["-m", "seed=0,1", f"data.root={sweep}", f"data.seed_dir={seed_dir}"])
    assert sorted(p.name for p in (sweep / "Cora" / "processed").iterdir()) == ["data.pt", "pre_filter.pt",
                                                                               "pre_transform.pt"]


def test_objective_values_name_what_is_missing():
    from dcomm.cli import objective_values
    from dcomm.config import ConfigError

    metrics = {"val_acc": 0.8, "bits": 3, "channel": "discrete"}
    assert objective_values(metrics, None) is metrics
    assert objective_values(metrics, ["bits", "val_acc"]) == [3.0, 0.8]
    with pytest.raises(ConfigError, match=r"objectives: nope not in this task's metrics \(available: bits, val_acc\)"):
        objective_values(metrics, ["val_acc", "nope"])


def test_the_cli_module_imports_no_torch(cli_env):
    """A fresh process: ``dcomm.cli`` (and the tracking it uses before a run) imports none of torch, TorchRL,
    PyG, wandb, tqdm or Ray; what a command pays before its pre-flight is the components it registers."""
    import subprocess
    import sys

    heavy = ("torch", "torchrl", "torch_geometric", "tensordict", "wandb", "tqdm", "ray")
    code = f"import sys, dcomm.cli, dcomm.tracking; print(sorted(m for m in {heavy!r} if m in sys.modules))"
    proc = subprocess.run([sys.executable, "-c", code], env=cli_env, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "[]"
