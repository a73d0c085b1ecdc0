"""The robustness table and figure (``dcomm.report.fault_figures``) from runs' ``robustness.json``, scored as the
task's report module says (``ROBUSTNESS``)."""

from __future__ import annotations

import json

from dcomm.report.arms import group
from dcomm.report.collect import collect
from dcomm.report.document import build_report
from dcomm.report.fault_figures import FILE, RECEIVERS, robustness_table
from dcomm.report.sections import robustness

from report_synth import GRID_BASE, assert_png, write_sweep


def _rows(scale: float):
    rows = [{"fault": "flip", "rate": 0.0, "return_over_oracle": scale, "erased_fraction": 0.0}]
    rows += [{"fault": "flip", "rate": p, "return_over_oracle": scale * (1 - 5 * p), "erased_fraction": 8 * p}
             for p in (0.01, 0.1)]
    rows += [{"fault": "erase", "rate": p, "return_over_oracle": scale * (1 - p), "erased_fraction": p}
             for p in (0.0, 0.5)]
    return rows


def test_robustness_rows_average_seeds_and_the_report_draws_them(tmp_path):
    runs = write_sweep(tmp_path / "sweep", {"grid_arm": "g_m16,g_m2_n2", "seed": "0,1"}, base=GRID_BASE)
    for i, run in enumerate(runs):
        (run / FILE).write_text(json.dumps({"seed": 0, "episodes": 8, "rows": _rows(0.9 + 0.02 * (i % 2))}))
    col = collect(tmp_path / "sweep")
    table = robustness_table(group(col.runs), "gridnav", robustness("gridnav"))
    assert len(table.rows) == 2 * 5
    first = next(r for r in table.rows if r["fault"] == "erase" and r["rate"] == 0.5)
    assert first["seeds"] == 2 and abs(first["return_over_oracle"] - 0.91 * 0.5) < 1e-12
    assert abs(first["erased_fraction"] - 0.5) < 1e-12
    report = build_report(col, tmp_path / "out")
    text = report.read_text()
    assert "gridnav: return / oracle return against channel faults" in text and "fig_robustness_gridnav.png" in text
    assert_png(tmp_path / "out" / "fig_robustness_gridnav.png")
    assert (tmp_path / "out" / "robustness_gridnav.csv").is_file()


def test_runs_without_robustness_add_nothing(tmp_path):
    write_sweep(tmp_path / "sweep", {"grid_arm": "g_m16", "seed": "0"}, base=GRID_BASE)
    col = collect(tmp_path / "sweep")
    assert robustness_table(group(col.runs), "gridnav", robustness("gridnav")) is None
    assert "fig_robustness" not in build_report(col, tmp_path / "out").read_text()


def test_a_holding_receivers_series_is_its_own_line_of_the_same_arm(tmp_path):
    (run,) = write_sweep(tmp_path / "sweep", {"grid_arm": "g_m16", "seed": "0"}, base=GRID_BASE)
    (run / FILE).write_text(json.dumps({"seed": 0, "episodes": 8, "rows": _rows(0.9)}))
    assert dict(RECEIVERS)["robustness_hold.json"] == ", receiver holds"  # dcomm-robustness --hold writes it
    (run / "robustness_hold.json").write_text(json.dumps({"seed": 0, "episodes": 8, "hold": True, "rows": _rows(0.95)}))
    col = collect(tmp_path / "sweep")
    table = robustness_table(group(col.runs), "gridnav", robustness("gridnav"))
    labels = sorted({r["arm"] for r in table.rows})
    assert len(labels) == 2 and labels[1] == labels[0] + ", receiver holds"
    held = next(r for r in table.rows if r["arm"] == labels[1] and r["fault"] == "erase" and r["rate"] == 0.5)
    assert abs(held["return_over_oracle"] - 0.95 * 0.5) < 1e-12
    build_report(col, tmp_path / "out")
    assert_png(tmp_path / "out" / "fig_robustness_gridnav.png")
