"""``dcomm-robustness``: the fault series of a run, written for the report."""

from __future__ import annotations

import json

from dcomm.deploy.robustness import FILE, HOLD_FILE, main, measure

from deploy_runs import trained  # noqa: F401  (the module-scoped tiny runs)


def test_series_start_fault_free_and_erasing_everything_erases_everything(trained):  # noqa: F811
    data = measure(trained("channel=discrete"), episodes=8, seed=2, flips=(0.5,), erases=(1.0,))
    rows = {(r["fault"], r["rate"]): r for r in data["rows"]}
    assert set(rows) == {("flip", 0.0), ("flip", 0.5), ("erase", 0.0), ("erase", 1.0)}
    assert {k: v for k, v in rows["flip", 0.0].items() if k != "fault"} == \
        {k: v for k, v in rows["erase", 0.0].items() if k != "fault"}
    assert rows["flip", 0.0]["erased_fraction"] == 0.0 and rows["erase", 1.0]["erased_fraction"] == 1.0
    assert rows["flip", 0.5]["erased_fraction"] > 0.9  # a frame of a few bytes almost never survives p = 0.5


def test_command_writes_robustness_json_and_rejects_bad_rates(trained, capsys):  # noqa: F811
    run_dir = trained("channel=discrete")
    assert main([str(run_dir), "--episodes", "4", "--flips", "0.1", "--erases", "0.2"]) == 0
    data = json.loads((run_dir / FILE).read_text())
    assert data["episodes"] == 4 and len(data["rows"]) == 4
    try:
        main([str(run_dir), "--flips", "2"])
    except SystemExit as exc:
        assert exc.code == 2
    assert "rates must lie in (0, 1], got 2.0" in capsys.readouterr().err
    assert main([str(run_dir), "--episodes", "4", "--flips", "0.1", "--erases", "0.2", "--hold"]) == 0
    held = json.loads((run_dir / HOLD_FILE).read_text())
    assert held["hold"] is True and json.loads((run_dir / FILE).read_text())["hold"] is False
    zeros = {(r["fault"], r["rate"]): r for r in data["rows"]}
    for r in held["rows"]:  # the same frames are lost; only what the receiver reads for them differs
        assert r["erased_fraction"] == zeros[r["fault"], r["rate"]]["erased_fraction"]
    fault_free = [r for r in held["rows"] if r["rate"] == 0.0]
    assert all(r["mean_return"] == zeros[r["fault"], 0.0]["mean_return"] for r in fault_free)


def test_a_vmas_run_is_scored_by_its_return_and_the_report_tables_it(trained):  # noqa: F811
    from dcomm.report.arms import group
    from dcomm.report.collect import collect
    from dcomm.report.fault_figures import robustness_table
    from dcomm.report.sections import robustness

    run_dir = trained("task=vmas", "channel=discrete")
    assert main([str(run_dir), "--episodes", "4", "--flips", "0.5", "--erases", "1.0"]) == 0
    rows = {(r["fault"], r["rate"]): r for r in json.loads((run_dir / FILE).read_text())["rows"]}
    assert "return_over_oracle" not in rows["flip", 0.0] and rows["erase", 1.0]["erased_fraction"] == 1.0
    table = robustness_table(group(collect(run_dir).runs), "vmas", robustness("vmas"))  # this run alone: the worker's other runs may repeat it
    assert {(r["fault"], r["rate"]) for r in table.rows} == set(rows)
    assert next(r for r in table.rows if r["rate"] == 0.0)["mean_return"] == rows["flip", 0.0]["mean_return"]
