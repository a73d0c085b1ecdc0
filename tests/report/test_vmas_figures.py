"""dcomm.report.vmas_figures: the return-against-wire-bits panels come from the VMAS table's rows."""

from __future__ import annotations

import pytest

from dcomm.report.arms import group
from dcomm.report.collect import collect
from dcomm.report.tables import vmas_table
from dcomm.report.vmas_figures import fig_vmas_bits, panels, target_line

from report_synth import VMAS_BASE, assert_png, compose, write_run

# (channel, lam, seed) -> (final return, wire bits per message)
VALUES = {("real", 0.0, 0): (-100.0, 320.0), ("real", 0.0, 1): (-120.0, 320.0), ("real", 0.0, 2): (-110.0, 320.0),
          ("discrete", 0.0, 0): (-105.0, 60.0), ("discrete", 0.0, 1): (-112.0, 56.0), ("discrete", 0.0, 2): (-99.0, 58.0),
          ("discrete", 0.01, 0): (-114.0, 30.0), ("discrete", 0.01, 1): (-116.0, 28.0), ("discrete", 0.01, 2): (-150.0, 26.0),
          ("discrete", 0.1, 0): (-130.0, 8.0), ("discrete", 0.1, 1): (-140.0, 9.0), ("discrete", 0.1, 2): (-135.0, 10.0),
          ("discrete", 1.0, 0): (-101.0, 2.0), ("none", 0.0, 0): (-140.0, 0.0)}


def _values(cfg):
    ret, wire = VALUES[cfg["channel"]["name"], cfg["loss"].get("lam", 0.0), cfg["seed"]]
    steps = cfg["train"].get("env_steps", 1000)
    return {"eval_return": ret - (20.0 if steps == 500 else 0.0), "eval_wire_bits_per_message": wire,
            "eval_payload_bits_per_message": wire / 2}


@pytest.fixture
def table(tmp_path):
    runs = [[f"channel={c}", f"loss.lam={lam}", f"seed={s}"] for c, lam, s in VALUES]
    runs += [["channel=real", "train.env_steps=500", "seed=0"], ["channel=discrete", "train.env_steps=500", "seed=0"]]
    runs += [["channel=discrete", "env.scenario=simple_speaker_listener", "seed=0"]]  # no real arm: no panel
    for i, over in enumerate(runs):
        write_run(tmp_path / f"run{i}", compose(over, VMAS_BASE), over, values=_values,
                  curve=lambda cfg: [{"env_steps": 1, "mean_return": -1.0, "seconds": 1.0}])
    return vmas_table(group(collect(tmp_path).runs))


def test_a_panel_per_recipe_with_a_real_arm_and_the_target_line_at_real_over_095(table):
    got = panels(table)
    assert len(got) == 2  # 1000 and 500 env steps of simple_reference; speaker_listener has no real arm
    (title, rows), (short_title, short) = sorted(got, key=lambda p: -len(p[1]))
    assert title == "simple_reference, env_steps=–" and short_title == "simple_reference, env_steps=500"
    assert target_line(rows) == pytest.approx(-110.0 / 0.95)
    assert target_line(short) == pytest.approx(-120.0 / 0.95)


def test_the_figure_circles_the_fewest_wire_bits_whose_median_reaches_the_line(table, tmp_path):
    f = fig_vmas_bits(table, tmp_path)
    assert_png(f.path)
    # lam=0.1 (9 bits) is below the line (-135 < -115.8); lam=1 reaches it with one seed only; lam=0.01's median
    # (-116) is below too, so M=16 at lam=0 (58 bits, median -105) is the cheapest that counts: the table says so
    assert "simple_reference: M=16 λ=0 env.scenario=simple_reference train.env_steps=–, 58.0 (ratio 1.048)." in table.caption
    assert "fewest wire bits whose median reaches that line" in f.caption


def test_no_figure_without_a_table(tmp_path):
    assert fig_vmas_bits(None, tmp_path) is None
