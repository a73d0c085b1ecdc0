"""dcomm.report.sections: a task's page is what its report module (Task.report) gives, else the generic sections."""

from __future__ import annotations

import json
import shutil
import sys
import types

from dcomm.registry import TASKS, Entry
from dcomm.report.arms import group
from dcomm.report.collect import collect
from dcomm.report.fault_figures import FILE
from dcomm.report.figures import Figure, palette
from dcomm.report.sections import Context, report_module, robustness, task_sections
from dcomm.report.tables import Table


class _Swarm:
    report = "swarm_report_for_test"


def _module(calls: list) -> types.ModuleType:
    mod = types.ModuleType("swarm_report_for_test")

    def sections(arms, ctx):
        calls.append(([a.label for a in arms], ctx.task))
        return [Table("swarm_own", "swarm: its own table", "caption", [{"arm": "x"}], [("arm", lambda r: r["arm"])])], \
            [Figure(ctx.out / "own.png", "its own figure", "caption")]

    mod.sections = sections
    mod.ROBUSTNESS = ("score", "score", "the score at every rate")
    return mod


def test_an_unregistered_task_gets_the_generic_table_and_curves(sweeps, tmp_path):
    arms = group(collect(sweeps["swarm"]).runs)
    assert report_module("swarm") is None and robustness("swarm") is None
    got = task_sections("swarm", arms, Context("swarm", tmp_path, palette(arms)))
    assert [t.name for t in got.tables] == ["swarm_metrics"] and got.all_metrics == []
    assert [f.path.name for f in got.figures] == ["swarm_curves.png"]


def test_a_task_with_a_report_module_gets_its_sections_robustness_and_the_metrics_as_csv(sweeps, tmp_path,
                                                                                         monkeypatch):
    calls: list = []
    monkeypatch.setitem(sys.modules, "swarm_report_for_test", _module(calls))
    monkeypatch.setitem(TASKS.entries, "swarm", Entry("swarm", _Swarm, object))
    root = tmp_path / "swarm"
    shutil.copytree(sweeps["swarm"], root)
    rows = [{"fault": "flip", "rate": r, "score": 1 - r, "erased_fraction": 0.0} for r in (0.0, 0.1)]
    for run in root.glob("run*"):
        (run / FILE).write_text(json.dumps({"rows": rows}))
    arms = group(collect(root).runs)
    got = task_sections("swarm", arms, Context("swarm", tmp_path, palette(arms)))
    assert calls == [([a.label for a in arms], "swarm")]
    assert [t.name for t in got.tables] == ["swarm_own", "robustness_swarm"]
    assert [f.path.name for f in got.figures] == ["own.png", "fig_robustness_swarm.png"]
    assert [t.name for t in got.all_metrics] == ["swarm_metrics"]
    assert robustness("swarm") == ("score", "score", "the score at every rate")


def test_a_task_class_without_a_report_module_gets_the_generic_sections(sweeps, tmp_path, monkeypatch):
    monkeypatch.setitem(TASKS.entries, "swarm", Entry("swarm", type("Plain", (), {"report": None}), object))
    arms = group(collect(sweeps["swarm"]).runs)
    got = task_sections("swarm", arms, Context("swarm", tmp_path, palette(arms)))
    assert [t.name for t in got.tables] == ["swarm_metrics"] and len(got.figures) == 1


def test_runs_from_before_the_bits_vocabulary_are_read_under_the_new_names():
    """An older Cora run's framed stream keeps its meaning under its new name, its training-prior
    information becomes the rate, and the entropy figure of a prior refitted to the evaluation's own
    messages is dropped rather than passed off as the new one; a run of the new vocabulary is untouched."""
    from pathlib import Path

    from dcomm.report.collect import Run
    from dcomm.report.sections import upgrade

    def run(metrics):
        return Run(path=Path("x"), status="finished", metrics=metrics, config=None, overrides=None, curve={})

    old = run({"task": "cora", "wire_bits_per_edge": 461.0, "entropy_bits_per_edge": 20.3,
               "rate_bits_per_edge": 20.1, "training_prior_bits_per_edge": 23.2, "test_acc": 0.8})
    upgrade(old)
    assert old.metrics == {"task": "cora", "framed_bits_per_edge": 461.0, "rate_bits_per_edge": 23.2, "test_acc": 0.8}
    grid = run({"task": "gridnav", "eval_wire_bits_per_message": 10.7, "eval_wire_bits_per_message_framed": 57.5,
                "greedy_wire_bits_per_message_memory": 9.0, "eval_wire_bits_per_episode": 636.6})
    upgrade(grid)
    assert grid.metrics == {"task": "gridnav", "eval_huffman_bits_per_message": 10.7,
                            "eval_framed_bits_per_message": 57.5, "greedy_huffman_repeat_bits_per_message": 9.0,
                            "eval_on_change_bits_per_episode": 636.6}
    new = run({"task": "cora", "framed_format": "f", "entropy_bits_per_edge": 23.3, "rate_bits_per_edge": 23.2})
    upgrade(new)
    assert new.metrics == {"task": "cora", "framed_format": "f", "entropy_bits_per_edge": 23.3, "rate_bits_per_edge": 23.2}
