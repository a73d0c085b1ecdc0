"""dcomm.report.tables: the thesis tables, the RL table and the table any task gets, checked against metrics.json."""

from __future__ import annotations

import json
import math
import statistics
from pathlib import Path

import pytest
from scipy import stats

from dcomm import reference
from dcomm.report.arms import group
from dcomm.report.collect import collect
from dcomm.report.tables import cheapest_reaching, metrics_table, vmas_table

from report_synth import VMAS_BASE, compose, read_csv, write_run


def _metrics(sweep: Path) -> list[dict]:
    return [json.loads(p.read_text()) for p in sorted(sweep.rglob("metrics.json"))]


def _t_ci(values: list[float]) -> tuple[float, float]:
    n = len(values)
    return statistics.mean(values), stats.t.ppf(0.975, n - 1) * statistics.stdev(values) / math.sqrt(n)


def test_table2_is_the_runs_mean_and_t_ci_beside_the_thesis(sweeps, reports):
    out = reports["levels"]
    table = read_csv(out / "table2_cora_levels.csv")
    text = (out / "report.md").read_text()
    thesis = {r["levels"]: float(r["val_accuracy"]) for r in reference.load("table2")}
    by_arm = {"real": (lambda c: c["channel"]["name"] == "real", "real"),
              "M=16": (lambda c: c["channel"].get("levels") == 16, "16"),
              "M=2 model.heads=8": (lambda c: c["channel"].get("levels") == 2 and c["model"]["heads"] == 8, "2")}
    assert set(table) == set(by_arm) | {"M=2 model.heads=16"}
    for arm, (match, ref) in by_arm.items():
        ms = [m for m in _metrics(sweeps["levels"]) if match(m["config"])]
        assert sorted(m["seed"] for m in ms) == [0, 1, 2]
        row = table[arm]
        assert row["n"] == "3" and row["seeds"] == "0 1 2" and row["unfinished"] == "0"
        for key in ("val_acc", "test_acc", "expected_bits_per_edge", "wire_bits_per_edge"):
            mean, ci = _t_ci([m[key] for m in ms])
            assert float(row[f"{key}_mean"]) == pytest.approx(mean, rel=1e-12, abs=1e-15)
            assert float(row[f"{key}_ci95"]) == pytest.approx(ci, rel=1e-9, abs=1e-12)
        assert float(row["thesis_val_acc"]) == thesis[ref]
        mean, ci = _t_ci([m["val_acc"] for m in ms])
        assert f"| {arm} | 3 | {mean:.4f} ± {ci:.4f} | {thesis[ref]:.4f} |" in text
    assert table["M=16"]["channel.levels"] == "16" and table["real"]["channel.levels"] == ""
    assert not (out / "table3_cora_penalty.csv").exists()  # no lambda > 0: no Table 3


def test_table3_matches_the_thesis_on_m_lambda_and_features_per_head(reports):
    out = reports["penalty"]
    t3 = read_csv(out / "table3_cora_penalty.csv")
    rows = {(r["channel"], r["levels"], r["message_length"], r["lambda"]): r for r in reference.load("table3")}

    def thesis(*key):
        r = rows[key]
        return float(r["val_accuracy"]), float(r["bits_per_edge"])

    want = {"M=16 λ=0.1 model.hidden=8": thesis("discrete", "16", "8", "1e-1"),
            "M=16 λ=0.001 model.hidden=8": thesis("discrete", "16", "8", "1e-3"),
            "M=16 λ=0 model.hidden=8": thesis("discrete", "16", "8", "0"),
            "M=8 λ=0.1": thesis("discrete", "8", "8", "1e-1"),
            "real model.hidden=8": thesis("real", "", "8", ""), "real model.hidden=1": thesis("real", "", "1", ""),
            "M=16 λ=0.3 model.hidden=8": None,  # beyond the thesis's lambda grid
            "M=16 λ=0.1 model.hidden=4": None}  # the thesis shortened only real messages
    for arm, ref in want.items():
        got = (t3[arm]["thesis_val_acc"], t3[arm]["thesis_bits_per_edge"])
        assert got == (("", "") if ref is None else tuple(repr(v) for v in ref)), arm
    assert t3["M=8 λ=0.1"]["loss.lam"] == "0.1" and t3["real model.hidden=1"]["model.hidden"] == "1"
    # the lambda = 0 arm of the hidden=4 series sits in Table 3 with its series; the pure-lambda-0 series
    # (none here) would go to Table 2, with the real baselines in both
    t2 = read_csv(out / "table2_cora_levels.csv") if (out / "table2_cora_levels.csv").exists() else {}
    assert "M=16 λ=0 model.hidden=4" in t3 and "M=16 λ=0 model.hidden=4" not in t2


def test_rl_table_steps_to_target(sweeps, reports):
    out = reports["grid"]
    text = (out / "report.md").read_text()
    table = read_csv(out / "rl_steps_to_target.csv")
    ms = _metrics(sweeps["grid"])
    for arm, (levels, size) in {"M=16": (16, 10), "M=2": (2, 2)}.items():
        mine = sorted((m for m in ms if m["levels"] == levels and m["message_size"] == size), key=lambda m: m["seed"])
        assert [m["seed"] for m in mine] == [0, 1]
        row = table[arm]
        assert row["model.message_size"] == str(size) and row["channel.levels"] == str(levels)
        for m in mine:
            assert row[f"steps_to_target_seed{m['seed']}"] == "not reached"
        assert row["median_steps_to_target"] == "not reached"
        assert f"| {arm} | not reached | s0: not reached; s1: not reached |" in text
        mean, ci = _t_ci([m["eval_len_over_oracle"] for m in mine])
        assert float(row["eval_len_over_oracle_mean"]) == pytest.approx(mean, rel=1e-12)
        assert float(row["eval_len_over_oracle_ci95"]) == pytest.approx(ci, rel=1e-9)
        for key in ("eval_wire_bits_per_episode", "eval_messages_sent_per_episode"):  # send on change
            assert float(row[f"{key}_mean"]) == pytest.approx(_t_ci([m[key] for m in mine])[0], rel=1e-12)
    assert "send on change: bits/episode" in text


def test_a_single_grid_run_that_reached_its_target(sweeps, reports):
    out = reports["grid_single"]
    m = json.loads((sweeps["grid_single"] / "metrics.json").read_text())
    row = read_csv(out / "rl_steps_to_target.csv")["RCL 40 bits"]
    assert int(float(row["median_steps_to_target"])) == m["steps_to_target"] == 1024
    assert row["steps_to_target_seed0"] == "1024"
    assert "| RCL 40 bits | 1024 | s0: 1024 |" in (out / "report.md").read_text()


def test_any_task_gets_every_numeric_metric_but_timings(sweeps):
    arms = group(collect(sweeps["swarm"]).runs)
    t = metrics_table("swarm", arms)
    assert [h for h, _ in t.markdown] == ["arm", "n", "score", "distance_left"]  # no *_seconds, *per_s, bool, text
    row = next(r for r in t.rows if r["arm"] == "pigeon post r=5 model.width=32")
    mean, ci = _t_ci([0.32, 0.42, 0.52])
    assert row["score_mean"] == pytest.approx(mean) and row["score_ci95"] == pytest.approx(ci)
    assert row["n"] == 3 and row["model.width"] == 32 and "seed_mean" not in row


VMAS_RETURNS = {("real", 0): -130.0, ("real", 1): -100.0, ("real", 2): -110.0,
                ("discrete", 0): -120.0, ("discrete", 1): -125.0, ("discrete", 2): -90.0, ("none", 0): -137.5}


def _vmas_values(cfg):
    ch, comm = cfg["channel"]["name"], cfg["env"]["comm"]
    anneal = 50.0 if cfg["train"].get("lr_anneal") else 0.0
    return {"eval_return": VMAS_RETURNS[ch, cfg["seed"]] + comm + anneal, "eval_payload_bits_per_message": 10.0 * cfg["seed"],
            "eval_wire_bits_per_message": 20.0, **({"eval_env_comm_coded_bits_per_message": 3.0} if comm else {})}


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


def test_cheapest_reaching_takes_the_fewest_wire_bits_per_scenario_among_arms_at_the_target_with_enough_seeds():
    def row(arm, scenario, ratio, wire, n=3):
        return {"arm": arm, "scenario": scenario, "real_median_over_median": ratio, "n": n,
                "eval_wire_bits_per_message_mean": wire}
    rows = [row("real", "a", 1.0, 320.0), row("lam0.01", "a", 0.94, 10.0), row("lam0.003", "a", 0.95, 30.0),
            row("lam0.1", "a", 1.2, 5.0, n=2), row("none", "a", None, 0.0), row("nan", "a", 1.0, math.nan),
            row("real", "b", 1.0, 320.0), row("m16", "b", 1.01, 60.0)]
    best = cheapest_reaching(rows)
    assert {k: r["arm"] for k, r in best.items()} == {"a": "lam0.003", "b": "m16"}
    assert cheapest_reaching(rows, target=0.9)["a"]["arm"] == "lam0.01"
    assert cheapest_reaching(rows, min_seeds=2)["a"]["arm"] == "lam0.1"
