"""dcomm.tasks.gridnav.report: env steps to target per seed and median, Figs. 3 and 4."""

from __future__ import annotations

import json

import pytest

from report_synth import assert_png, read_csv, sweep_metrics, t_ci


def test_rl_table_steps_to_target(sweeps, reports):
    out = reports["grid"]
    text = (out / "report.md").read_text()
    table = read_csv(out / "rl_steps_to_target.csv")
    ms = sweep_metrics(sweeps["grid"])
    for arm, (levels, size) in {"M=16": (16, 10), "M=2": (2, 2)}.items():
        mine = sorted((m for m in ms if m["levels"] == levels and m["message_size"] == size), key=lambda m: m["seed"])
        assert [m["seed"] for m in mine] == [0, 1]
        row = table[arm]
        assert row["model.message_size"] == str(size) and row["channel.levels"] == str(levels)
        for m in mine:
            assert row[f"steps_to_target_seed{m['seed']}"] == "not reached"
        assert row["median_steps_to_target"] == "not reached"
        assert f"| {arm} | not reached | s0: not reached; s1: not reached |" in text
        mean, ci = t_ci([m["eval_len_over_oracle"] for m in mine])
        assert float(row["eval_len_over_oracle_mean"]) == pytest.approx(mean, rel=1e-12)
        assert float(row["eval_len_over_oracle_ci95"]) == pytest.approx(ci, rel=1e-9)
        for key in ("eval_on_change_bits_per_episode", "eval_messages_sent_per_episode"):  # send on change
            assert float(row[f"{key}_mean"]) == pytest.approx(t_ci([m[key] for m in mine])[0], rel=1e-12)
    assert "send on change: bits/episode" in text


def test_a_single_grid_run_that_reached_its_target(sweeps, reports):
    out = reports["grid_single"]
    m = json.loads((sweeps["grid_single"] / "metrics.json").read_text())
    row = read_csv(out / "rl_steps_to_target.csv")["RCL 40 bits"]
    assert int(float(row["median_steps_to_target"])) == m["steps_to_target"] == 1024
    assert row["steps_to_target_seed0"] == "1024"
    assert "| RCL 40 bits | 1024 | s0: 1024 |" in (out / "report.md").read_text()


def test_fig3_by_channel_and_fig4_by_capacity(reports):
    for name, files in (("grid", ("fig4_rl_capacity.png",)), ("grid_single", ("fig3_rl_channels.png",))):
        text = (reports[name] / "report.md").read_text()
        for f in files:
            assert_png(reports[name] / f)
            assert f"]({f})" in text
        assert "## gridnav: all metrics by arm" not in text and (reports[name] / "gridnav_metrics.csv").is_file()
    assert not (reports["grid"] / "fig3_rl_channels.png").exists()  # only the discrete channel: no channel figure
