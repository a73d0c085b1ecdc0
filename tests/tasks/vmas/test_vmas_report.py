"""dcomm.tasks.vmas.report: the returns table (median per arm against the best real median) and the
return-against-wire-bits panels drawn from its rows; the page has its table once."""

from __future__ import annotations

import math

import pytest

from dcomm.report.arms import group
from dcomm.report.collect import collect
from dcomm.report.document import build_report
from dcomm.tasks.vmas.report import cheapest_reaching, fig_vmas_bits, panels, target_line, vmas_table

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
    return {"eval_return": ret - (20.0 if steps == 500 else 0.0), "eval_framed_bits_per_message": wire,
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


def test_the_figure_circles_the_fewest_framed_bits_whose_median_reaches_the_line(table, tmp_path):
    f = fig_vmas_bits(table, tmp_path)
    assert_png(f.path)
    # lam=0.1 (9 bits) is below the line (-135 < -115.8); lam=1 reaches it with one seed only; lam=0.01's median
    # (-116) is below too, so M=16 at lam=0 (58 bits, median -105) is the cheapest that counts: the table says so
    # its label, "M=16 λ=0 env.scenario=simple_reference train.env_steps=–", is over 40 characters: numbered
    assert "simple_reference: M=16 #2, 58.0 (ratio 1.048)." in table.caption
    assert "fewest framed bits whose median reaches that line" in f.caption


def test_no_figure_without_a_table(tmp_path):
    assert fig_vmas_bits(None, tmp_path) is None


def test_the_page_has_the_returns_table_once_and_the_metrics_as_csv(table, tmp_path):
    text = build_report(collect(tmp_path), tmp_path / "out").read_text()
    assert text.count("## vmas: final return per seed and median, against real") == 1
    assert "## vmas: all metrics by arm" not in text and "[vmas_metrics.csv](vmas_metrics.csv) (all metrics)" in text
    for f in ("vmas_return_vs_bits.png", "vmas_curves.png"):
        assert f"]({f})" in text
        assert_png(tmp_path / "out" / f)


VMAS_RETURNS = {("real", 0): -130.0, ("real", 1): -100.0, ("real", 2): -110.0,
                ("discrete", 0): -120.0, ("discrete", 1): -125.0, ("discrete", 2): -90.0, ("none", 0): -137.5}


def _vmas_values(cfg):
    ch, comm = cfg["channel"]["name"], cfg["env"]["comm"]
    anneal = 50.0 if cfg["train"].get("lr_anneal") else 0.0
    return {"eval_return": VMAS_RETURNS[ch, cfg["seed"]] + comm + anneal, "eval_payload_bits_per_message": 10.0 * cfg["seed"],
            "eval_framed_bits_per_message": 20.0, **({"eval_env_comm_coded_bits_per_message": 3.0} if comm else {})}


def test_vmas_table_gives_each_seed_the_median_and_the_ratio_to_the_best_real_median(tmp_path):
    runs = [(["channel=real", f"seed={s}"]) for s in range(3)] + [["channel=discrete", f"seed={s}"] for s in range(3)]
    runs += [["channel=none", "seed=0"], ["channel=none", "env.comm=4", "seed=0"]]
    runs += [["channel=real", "train.lr_anneal=true", "seed=0"]]  # another recipe: better, but not the reference
    for i, over in enumerate(runs):
        write_run(tmp_path / f"run{i}", compose(over, VMAS_BASE), over, values=_vmas_values,
                  curve=lambda cfg: [{"env_steps": 1, "mean_return": -1.0, "seconds": 1.0}])
    t = vmas_table(group(collect(tmp_path).runs))
    rows = {(r["channel"], r.get("env.comm"), r.get("train.lr_anneal")): r for r in t.rows}
    real, m16 = rows["real", None, None], rows["discrete", None, None]
    assert rows["real", None, True]["real_median_over_median"] == 1.0
    assert [real[f"eval_return_seed{s}"] for s in range(3)] == [-130.0, -100.0, -110.0]
    assert real["median_eval_return"] == -110.0 and real["real_median_over_median"] == 1.0
    assert m16["median_eval_return"] == -120.0 and m16["real_median_over_median"] == pytest.approx(110 / 120)
    assert rows["none", 4, None]["real_median_over_median"] == pytest.approx(110 / 133.5)
    assert rows["none", 4, None]["eval_env_comm_coded_bits_per_message_mean"] == 3.0
    assert math.isnan(rows["none", None, None]["eval_env_comm_coded_bits_per_message_mean"])
    assert m16["eval_payload_bits_per_message_mean"] == 10.0
    md = t.to_markdown()
    assert "| M=16 | 3 | s0: -120.0; s1: -125.0; s2: -90.0 | -120.0 | 0.917 |" in md
    # M=16 is below 0.95 of real and the other real arm has one seed: real's own arm is the cheapest that reaches it
    assert "seeds, simple_reference: real train.lr_anneal=–, 20.0 (ratio 1.000)." in t.caption


def test_cheapest_reaching_takes_the_fewest_framed_bits_per_scenario_among_arms_at_the_target_with_enough_seeds():
    def row(arm, scenario, ratio, wire, n=3):
        return {"arm": arm, "scenario": scenario, "real_median_over_median": ratio, "n": n,
                "eval_framed_bits_per_message_mean": wire}
    rows = [row("real", "a", 1.0, 320.0), row("lam0.01", "a", 0.94, 10.0), row("lam0.003", "a", 0.95, 30.0),
            row("lam0.1", "a", 1.2, 5.0, n=2), row("none", "a", None, 0.0), row("nan", "a", 1.0, math.nan),
            row("real", "b", 1.0, 320.0), row("m16", "b", 1.01, 60.0)]
    best = cheapest_reaching(rows)
    assert {k: r["arm"] for k, r in best.items()} == {"a": "lam0.003", "b": "m16"}
    assert cheapest_reaching(rows, target=0.9)["a"]["arm"] == "lam0.01"
    assert cheapest_reaching(rows, min_seeds=2)["a"]["arm"] == "lam0.1"
