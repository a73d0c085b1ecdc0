"""Extending dcomm without editing it: a channel in one module and a task in one package plus its YAML,
both outside ``dcomm/`` (``examples/``), loaded through ``DCOMM_PLUGINS``, trained by the ``dcomm`` command
on Cora, gridnav and the new task, checkpointed and resumed by the runner, and reported.

The trainings call the command's entry point in-process (:func:`dcomm.cli.main`, the plugins on
``sys.path`` and in ``DCOMM_PLUGINS``, unloaded again afterwards); the real console script loads the
plugins in a fresh process in :func:`test_help_lists_plugin_options`."""

from __future__ import annotations

import contextlib
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
EXAMPLES = REPO / "examples"
BIN = Path(sys.executable).parent
GRID = ["task=gridnav", "env.size=4", "env.num_envs=8", "env.max_steps=10", "train.steps_per_update=4",
        "train.env_steps=640", "train.eval_every=64", "model.message_size=4"]


def _env(plugins: str) -> dict[str, str]:
    path = os.pathsep.join(filter(None, [str(EXAMPLES), os.environ.get("PYTHONPATH")]))
    return {**os.environ, "WANDB_MODE": "disabled", "OMP_NUM_THREADS": "1", "PYTHONPATH": path,
            "DCOMM_PLUGINS": plugins}


def _args(tmp: Path, seed_dir: Path, *args: str) -> list[str]:
    return [*args, "train.threads=1", "logger=csv", "progress=false", f"data.root={tmp / 'data'}",
            f"data.seed_dir={seed_dir}"]


def _metrics(run: Path) -> dict:
    return json.loads((run / "metrics.json").read_text())


@contextlib.contextmanager
def _examples_unloaded():
    """The example plugins imported in-process within it are gone after it: their modules, registry entries, YAML
    folders and ConfigStore options (other tests in this process compare option lists with conf/)."""
    from hydra.core.config_store import ConfigStore

    import dcomm.registry as registry

    before = set(sys.modules)
    try:
        yield
    finally:
        new = [m for m in set(sys.modules) - before
               if str(getattr(sys.modules[m], "__file__", None) or "").startswith(str(EXAMPLES))]
        roots = {m.split(".")[0] for m in new}
        repo = ConfigStore.instance().repo
        for group, reg in registry.REGISTRIES.items():
            for name, entry in list(reg.entries.items()):
                if any(o is not None and o.__module__.split(".")[0] in roots for o in (entry.cls, entry.config)):
                    del reg.entries[name]
                    for key in (f"{name}_schema.yaml", f"{name}.yaml"):
                        repo.get(group, {}).pop(key, None)
        for path in list(registry.CONFIG_DIRS):
            if EXAMPLES.resolve() in path.parents:
                for option in path.glob("*/*.yaml"):
                    repo.get(option.parent.name, {}).pop(option.name, None)
                registry.CONFIG_DIRS.remove(path)
        registry._loaded.difference_update(roots)
        for name in new:
            sys.modules.pop(name, None)


@pytest.fixture(scope="module")
def plugin_runs(tmp_path_factory, seed_dir, dcomm_main_in) -> Path:
    """The example channel on Cora and gridnav, the example task on the discrete channel (a 2-job
    sweep, seeds 0 and 1), all under one folder; ``dcomm`` in-process with ``DCOMM_PLUGINS`` set."""
    root = tmp_path_factory.mktemp("plugins")
    runs = {
        "cora_sr": ["channel=stochround", "channel.levels=4", "train.epochs=20", "model.heads=2",
                    f"hydra.run.dir={root}/cora_sr"],
        "grid_sr": [*GRID, "channel=stochround", f"hydra.run.dir={root}/grid_sr"],
        "relay": ["-m", "task=relay", "channel=discrete", "channel.levels=4", "seed=0,1",
                  f"hydra.sweep.dir={root}/relay"],
    }
    with pytest.MonkeyPatch.context() as mp, _examples_unloaded():
        mp.syspath_prepend(str(EXAMPLES))
        mp.setenv("DCOMM_PLUGINS", "stochastic_rounding,relay_task")
        for name, args in runs.items():
            proc = dcomm_main_in(root, *_args(root, seed_dir, *args))
            assert proc.returncode == 0, f"{name}:\n{proc.stdout[-2000:]}\n{proc.stderr[-3000:]}"
    return root


def test_examples_live_outside_the_package():
    assert (EXAMPLES / "stochastic_rounding.py").is_file()
    assert sorted(p.relative_to(EXAMPLES / "relay_task").as_posix() for p in (EXAMPLES / "relay_task").rglob("*")
                  if p.is_file() and "__pycache__" not in p.parts) == ["__init__.py", "conf/task/relay.yaml", "deploy.py",
                                                                       "env.py", "report.py"]


def test_plugin_channel_trains_on_cora(plugin_runs):
    m = _metrics(plugin_runs / "cora_sr")
    assert m["channel"] == "stochround" and m["channel_label"] == "stochastic rounding M=4"
    assert m["config"]["channel"] == {"name": "stochround", "levels": 4}
    assert m["edges"] == 10556 and m["elements_per_edge"] == 2 * 8 + 7  # a 2-head GAT: 2 x 8 hidden, then 7 classes
    # every element costs its codeword: 0, 1 or 1 bit for M=4 (k+1 = 1, 2, 3, 4 -> 0, 1, 1, 2 bits)
    assert 0 < m["payload_bits_per_edge"] <= 2 * 23
    # the Elias-gamma stream frames each element (2L + 1 bits) plus one header per layer
    assert m["framed_bits_per_edge"] > 23 + m["payload_bits_per_edge"]
    assert m["val_acc"] > 0.2  # above the 7-class chance level of a model that learned nothing


def test_plugin_channel_trains_on_gridnav(plugin_runs):
    m = _metrics(plugin_runs / "grid_sr")
    assert m["channel"] == "stochround" and m["env_steps"] == 640
    assert m["eval_payload_bits_per_message"] <= 2 * 4
    # symbols were sent, so the whole-message code was fitted and really decoded
    assert m["eval_huffman_bits_per_message"] > 0 and m["eval_codebook_messages"] >= 1


def test_plugin_task_learns_and_is_recorded(plugin_runs):
    runs = sorted(p.parent for p in (plugin_runs / "relay").glob("*/metrics.json"))
    assert len(runs) == 2
    for run in runs:
        m = _metrics(run)
        assert m["task"] == "relay" and m["channel_label"] == "M=4"
        assert m["accuracy"] == 1.0  # 16 items through 4 elements x 4 levels: learned exactly
        assert (run / "model.pt").is_file() and not (run / "checkpoint.pt").exists()
        rows = (run / "train.csv").read_text().splitlines()
        assert rows[0] == "step,loss,accuracy,payload_bits_per_message" and len(rows) == 1 + 6


@pytest.fixture
def unload_examples():
    """The example plugins a test imports in-process are gone after it (:func:`_examples_unloaded`)."""
    with _examples_unloaded():
        yield


def test_plugin_task_resumes_bit_for_bit(tmp_path, monkeypatch, unload_examples):
    """The runner checkpoints a plugin task like any other: a run interrupted after a checkpoint and
    resumed ends exactly where an uninterrupted one does (timing aside)."""
    from hydra import compose, initialize_config_dir

    from dcomm.config import CONF_DIR, register_schemas, to_objects
    from dcomm.runner import run

    monkeypatch.syspath_prepend(str(EXAMPLES))
    monkeypatch.setenv("DCOMM_PLUGINS", "relay_task")
    register_schemas()
    import relay_task

    with initialize_config_dir(str(CONF_DIR), version_base="1.3"):
        objs = to_objects(compose("config", overrides=[
            "task=relay", "channel=discrete", "channel.seed=5", "train.steps=120", "train.eval_every=40",
            "train.checkpoint_every=30", "train.threads=1", "logger=csv"]))
    whole = run(objs, tmp_path / "whole", seed=3)
    step = relay_task.RelayTask.train_iteration

    def interrupted(self):
        if self.step == 95:
            raise KeyboardInterrupt
        return step(self)

    monkeypatch.setattr(relay_task.RelayTask, "train_iteration", interrupted)
    with pytest.raises(KeyboardInterrupt):
        run(objs, tmp_path / "cut", seed=3)
    assert (tmp_path / "cut" / "checkpoint.pt").is_file() and not (tmp_path / "cut" / "metrics.json").exists()
    monkeypatch.setattr(relay_task.RelayTask, "train_iteration", step)
    resumed = run(objs, tmp_path / "cut", seed=3, resume=True)
    drop = ("train_seconds",)
    assert {k: v for k, v in resumed.items() if k not in drop} == {k: v for k, v in whole.items() if k not in drop}
    assert (tmp_path / "cut" / "train.csv").read_text() == (tmp_path / "whole" / "train.csv").read_text()


def test_report_names_plugin_arms(plugin_runs, tmp_path, monkeypatch):
    """dcomm-report in-process (its main), without the plugins: it reads what the runs recorded."""
    from dcomm.report.cli import main as report_main

    monkeypatch.delenv("DCOMM_PLUGINS", raising=False)
    out = tmp_path / "report"
    report_main([str(plugin_runs), "--out", str(out)])
    text = (out / "report.md").read_text()
    assert "stochastic rounding M=4" in text
    assert "relay" in text and "accuracy" in text  # the unknown task gets the generic table
    assert list(out.glob("*.png"))


def test_help_lists_plugin_options(tmp_path):
    proc = subprocess.run([str(BIN / "dcomm"), "--help"], cwd=tmp_path, env=_env("stochastic_rounding,relay_task"),
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    rows = {line.split()[0]: line for line in proc.stdout.splitlines() if line.startswith("  ") and line.split()}
    assert "stochround" in rows["channel"] and "discrete" in rows["channel"]
    assert "relay" in rows["task"] and "relay" in rows["model"] and "relay" in rows["train"]
    assert "_schema" not in proc.stdout


def test_a_missing_plugin_is_one_line(tmp_path, dcomm_main, monkeypatch, assert_one_line_error, assert_nothing_written):
    """In-process (dcomm.cli.main); the real console script's start is test_help_lists_plugin_options."""
    monkeypatch.setenv("DCOMM_PLUGINS", "no_such_plugin_module")
    proc = dcomm_main("train.epochs=1")
    assert proc.returncode == 2
    assert proc.stderr.startswith("dcomm: error: dcomm plugin 'no_such_plugin_module'")
    assert_one_line_error(proc)
    assert_nothing_written(tmp_path)
