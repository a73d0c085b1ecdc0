"""dcomm.tasks.cora.report: thesis Tables 2 and 3 beside the thesis, Figs. 5 and 6 on the page, the metrics table as
CSV only."""

from __future__ import annotations


import pytest

from dcomm import reference
from dcomm.report.sections import report_module, robustness
from dcomm.tasks.cora import report

from report_synth import assert_png, compose, read_csv, sweep_metrics, t_ci, write_run


def test_table2_is_the_runs_mean_and_t_ci_beside_the_thesis(sweeps, reports):
    out = reports["levels"]
    table = read_csv(out / "table2_cora_levels.csv")
    text = (out / "report.md").read_text()
    thesis = {r["levels"]: float(r["val_accuracy"]) for r in reference.load("table2")}
    by_arm = {"real": (lambda c: c["channel"]["name"] == "real", "real"),
              "M=16": (lambda c: c["channel"].get("levels") == 16, "16"),
              "M=2": (lambda c: c["channel"].get("levels") == 2 and c["model"]["heads"] == 8, "2")}
    assert set(table) == set(by_arm) | {"m2_wide"}
    for arm, (match, ref) in by_arm.items():
        ms = [m for m in sweep_metrics(sweeps["levels"]) if match(m["config"])]
        assert sorted(m["seed"] for m in ms) == [0, 1, 2]
        row = table[arm]
        assert row["n"] == "3" and row["seeds"] == "0 1 2" and row["unfinished"] == "0"
        for key in ("val_acc", "test_acc", "expected_bits_per_edge", "framed_bits_per_edge"):
            mean, ci = t_ci([m[key] for m in ms])
            assert float(row[f"{key}_mean"]) == pytest.approx(mean, rel=1e-12, abs=1e-15)
            assert float(row[f"{key}_ci95"]) == pytest.approx(ci, rel=1e-9, abs=1e-12)
        assert float(row["thesis_val_acc"]) == thesis[ref]
        mean, ci = t_ci([m["val_acc"] for m in ms])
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


def test_optuna_report_draws_the_front(reports):
    out = reports["optuna"]
    text = (out / "report.md").read_text()
    assert "Optuna Pareto front (val_acc vs expected_bits_per_edge), optimization_results.yaml" in text
    assert_png(out / "fig6_acc_vs_bits.png")


def test_the_page_has_cora_s_figures_and_its_metrics_as_csv_only(reports):
    assert report_module("cora") is report and robustness("cora") == report.ROBUSTNESS
    text = (reports["cora"] / "report.md").read_text()
    for f in ("fig5_cora_curves.png", "fig6_acc_vs_bits.png"):
        assert_png(reports["cora"] / f)
        assert f"]({f})" in text
    assert "## cora: all metrics by arm" not in text and "[cora_metrics.csv](cora_metrics.csv) (all metrics)" in text
    assert (reports["cora"] / "cora_metrics.csv").is_file() and not (reports["cora"] / "cora_curves.png").exists()


def test_another_graph_and_layer_are_named_and_have_no_thesis_columns(tmp_path):
    """A CiteSeer sweep of two layers: the table is named by its graph, its arms by their layer, and the
    thesis (the GAT on Cora's standard split) stands beside none of them."""
    from dcomm.report.collect import collect
    from dcomm.report.document import build_report

    for model in ("gat", "gcn"):
        for ch in (["channel=real"], ["channel=discrete", "channel.levels=16"]):
            for s in (0, 1):
                over = [*ch, f"model.name={model}", "task.dataset=CiteSeer", f"seed={s}"]
                write_run(tmp_path / "sweep" / f"{model}{ch[-1]}{s}", compose(over), over)
    build_report(collect(tmp_path / "sweep"), tmp_path / "page")
    text = (tmp_path / "page" / "report.md").read_text()
    assert "## Table 2: CiteSeer accuracy by channel and message levels M" in text and "Cora accuracy" not in text
    assert "thesis" not in text.split("## Table 2", 1)[1].split("##", 1)[0]  # no thesis column, no thesis note
    table = read_csv(tmp_path / "page" / "table2_cora_levels.csv")
    assert sorted(table) == ["M=16 model=gat", "M=16 model=gcn", "real model=gat", "real model=gcn"]

