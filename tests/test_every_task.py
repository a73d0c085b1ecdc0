"""Every registered task, built-in or plugin, the whole way through dcomm and by its protocol only:
train a tiny run (its ``Task.smoke`` overrides), interrupt and resume it (bit-identical to the
uninterrupted run), report it (its own sections), and where its Task names an execution module,
evaluate it in one process, deploy it apart (the same actions or predictions) and score it under faults."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest
from omegaconf import OmegaConf

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
PLUGIN = "relay_task"


def _builtin_tasks() -> list[str]:
    from dcomm.registry import TASKS, load_plugins

    load_plugins()
    return TASKS.names()


#: the example plugin's tasks (imported by the fixture below, so that collecting this file registers nothing)
PLUGIN_TASKS = ["relay"]
TASK_NAMES = _builtin_tasks() + PLUGIN_TASKS


@pytest.fixture(scope="module")
def plugin_env():
    """The example plugin on the path and in DCOMM_PLUGINS (for the processes execution starts), its
    registrations undone afterwards so other tests in this worker see the built-ins only."""
    import importlib
    import sys

    from dcomm import registry
    from dcomm.registry import CONFIG_DIRS, REGISTRIES

    saved = ({g: dict(r.entries) for g, r in REGISTRIES.items()}, list(CONFIG_DIRS))
    mp = pytest.MonkeyPatch()
    mp.syspath_prepend(str(EXAMPLES))
    mp.setenv("DCOMM_PLUGINS", PLUGIN)
    importlib.import_module(PLUGIN)
    yield
    mp.undo()
    for group, entries in saved[0].items():
        REGISTRIES[group].entries = entries
    CONFIG_DIRS[:] = saved[1]
    for name in [m for m in sys.modules if m == PLUGIN or m.startswith(PLUGIN + ".")]:
        del sys.modules[name]
    registry._loaded.discard(PLUGIN)


def _objs(name: str, tmp: Path):
    from composing import compose_config
    from dcomm.config import to_objects
    from dcomm.registry import TASKS

    cfg = compose_config(f"task={name}", *TASKS[name].cls.smoke, "train.threads=1", "train.checkpoint_every=1",
                         "logger=csv", f"data.root={tmp / 'data'}")
    return cfg, to_objects(cfg)


def _results(metrics: dict) -> str:
    """The metrics without timings, as text (so NaN equals NaN)."""
    timing = re.compile(r"second|time|duration|per_s|sps|throughput")
    return json.dumps({k: v for k, v in metrics.items() if not timing.search(k)}, sort_keys=True)


def test_every_task_has_a_smoke_config_and_the_plugin_is_among_them(plugin_env):
    from dcomm.registry import TASKS

    assert {"cora", "gridnav", "vmas", "relay"} <= set(TASK_NAMES) == set(TASKS.names())
    assert all(TASKS[n].cls.smoke for n in TASK_NAMES)


def _cases():
    """(task, apart): the built-ins' paths are covered piece by piece in tests/deploy, tests/report and
    test_runner.py, so they run whole in make test-slow only; the plugin's only here, so it runs in make
    test, but deployed apart (a process per agent, seconds of imports each) in make test-slow only: make test
    deploys a team's agents in processes in tests/deploy/test_deploy.py::
    test_deploy_in_processes_equals_eval_in_one[discrete-perfect], starts a process that loads the plugins
    DCOMM_PLUGINS names in test_plugins.py::test_help_lists_plugin_options, and evaluates and scores the
    plugin's team here, in one process, through the same agent ends (dcomm.deploy.agent.AgentEnd)."""
    for n in TASK_NAMES:
        if n in ("cora", "gridnav", "vmas"):
            yield pytest.param(n, True, marks=pytest.mark.slow, id=n)
        else:
            yield pytest.param(n, False, id=n)
            yield pytest.param(n, True, marks=pytest.mark.slow, id=f"{n}-deployed")


@pytest.mark.parametrize("name, apart", list(_cases()))
def test_a_task_trains_resumes_reports_and_executes_through_its_protocol(name, apart, tmp_path, monkeypatch,
                                                                         plugin_env):
    from dcomm.registry import TASKS
    from dcomm.runner import run

    cls = TASKS[name].cls
    cfg, objs = _objs(name, tmp_path)
    whole = run(objs, tmp_path / "whole", seed=1)

    step, calls = cls.train_iteration, []

    def interrupted(self):
        calls.append(1)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return step(self)

    monkeypatch.setattr(cls, "train_iteration", interrupted)
    with pytest.raises(KeyboardInterrupt):
        run(objs, tmp_path / "cut", seed=1)
    monkeypatch.setattr(cls, "train_iteration", step)
    assert (tmp_path / "cut" / "checkpoint.pt").is_file()
    resumed = run(objs, tmp_path / "cut", seed=1, resume=True)
    assert _results(resumed) == _results(whole)
    run_dir = tmp_path / "cut"
    (run_dir / "run_info.json").write_text(json.dumps({"config": OmegaConf.to_container(cfg, resolve=True)}))

    if cls.execution is not None:
        _executes(run_dir, tmp_path, apart)

    from dcomm.report.collect import collect
    from dcomm.report.document import build_report

    page = build_report(collect(run_dir), tmp_path / "report").read_text()
    assert f"| {name} |" in page  # the arms table names the task
    own = {p.name for p in (tmp_path / "report").glob("*.csv")} - {"runs.csv", "arms.csv", f"{name}_metrics.csv"}
    if cls.report is not None:  # the task's own tables, beside the generic every-metric CSV
        assert own and all(f"]({t})" in page for t in own)
    if cls.execution is not None:  # scored under faults by the score its run recorded
        assert f"robustness_{name}.csv" in own


def _executes(run_dir: Path, tmp_path: Path, apart: bool) -> None:
    """Evaluated in one process; with ``apart`` also deployed (the same actions or predictions); scored
    under faults."""
    import os

    from dcomm.deploy.base import load_run
    from dcomm.deploy.cli import deploy_main, eval_main
    from dcomm.deploy.robustness import FILE, main as robustness_main

    run = load_run(run_dir)
    small = ["--episodes", "4"] if "--episodes" in run.options else []
    assert eval_main([str(run_dir), *small, "--seed", "2", "--out", str(tmp_path / "eval.json")]) == 0
    one = json.loads((tmp_path / "eval.json").read_text())
    same = "actions_sha256" if "actions_sha256" in one else "predictions_sha256"
    assert one[same] and one["processes"] == [os.getpid()]
    if same == "actions_sha256":
        assert one["frame_bits"] > 0
    if apart:
        assert deploy_main([str(run_dir), *small, "--seed", "2", "--out", str(tmp_path / "deploy.json")]) == 0
        many = json.loads((tmp_path / "deploy.json").read_text())
        assert one[same] == many[same]
        if same == "actions_sha256":  # a team: the same frames whichever process sends them
            assert one["frame_bits"] == many["frame_bits"] > 0
        else:  # a graph: frames cross only the cut links of the deployed partitions
            assert one["cut_links"] == 0 < many["cut_links"] and many["frame_bits"] > 0
        assert len(set(many["processes"])) > 1
    assert robustness_main([str(run_dir), *small, "--flips", "0.5", "--erases", "1.0"]) == 0
    data = json.loads((run_dir / FILE).read_text())
    rows = {(r["fault"], r["rate"]): r for r in data["rows"]}
    assert rows["erase", 1.0]["erased_fraction"] == 1.0 and data["score"]["key"] in rows["flip", 0.0]
