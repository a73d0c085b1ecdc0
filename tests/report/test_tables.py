"""dcomm.report.tables: the table any task gets, checked against metrics.json (the tasks' own: tests/tasks/)."""

from __future__ import annotations

import pytest

from dcomm.report.arms import group
from dcomm.report.collect import collect
from dcomm.report.tables import metrics_table

from report_synth import t_ci


def test_any_task_gets_every_numeric_metric_but_timings(sweeps):
    arms = group(collect(sweeps["swarm"]).runs)
    t = metrics_table("swarm", arms)
    assert [h for h, _ in t.markdown] == ["arm", "n", "score", "distance_left"]  # no *_seconds, *per_s, bool, text
    row = next(r for r in t.rows if r["arm"] == "pigeon post r=5 model.width=32")
    mean, ci = t_ci([0.32, 0.42, 0.52])
    assert row["score_mean"] == pytest.approx(mean) and row["score_ci95"] == pytest.approx(ci)
    assert row["n"] == 3 and row["model.width"] == 32 and "seed_mean" not in row
