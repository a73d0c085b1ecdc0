"""dcomm.report.document: the page: where its numbers came from, what is missing, no absolute paths."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import pytest
import yaml

from dcomm.report.collect import collect
from dcomm.report.document import build_report

from report_synth import COMMIT, CPU, HOST, assert_png, compose, read_csv, write_run


def _links(text: str) -> list[str]:
    return re.findall(r"\]\(([^)]+)\)", text)


def test_the_page_says_where_its_numbers_came_from(reports):
    text = (reports["cora"] / "report.md").read_text()
    head = text.split("## Completeness")[0]
    assert head.startswith("# dcomm report: cora\n")
    assert f"`{COMMIT}` (12 runs)" in head
    assert "`fedcba9876543210fedcba9876543210fedcba98` **dirty** (uncommitted changes) (30 runs)" in head
    assert "- **Runs started**: 2025-03-01 10:00 UTC – 2025-03-02 08:30 UTC (42 sessions)" in head
    assert f"- **Machine**: `{HOST}`: {CPU}, 16 cores (2 usable), Linux-6.1-x86_64 (all runs)" in head
    assert "- **Torch threads**: 1 (train.threads) (all runs)" in head
    assert "python 3.11.9, torch 2.13.0" in head and "- **Report**: written " in head


def test_the_page_names_no_absolute_path(sweeps, tmp_path):
    out = tmp_path / "docs" / "results" / "cora"
    text = build_report(collect(sweeps["cora"]), out, title="Cora: thesis Tables 2 and 3").read_text()
    assert text.startswith("# Cora: thesis Tables 2 and 3\n")
    for where in (str(sweeps["root"]), str(tmp_path), str(Path.home())):
        assert where not in text
    assert not re.search(r"(?<![\w.])/(tmp|home|work|Users)/", text)
    for f in out.iterdir():
        if f.suffix in (".csv", ".json"):
            assert str(sweeps["root"]) not in f.read_text(), f.name
    links = _links(text)
    assert "fig6_acc_vs_bits.png" in links and "table3_cora_penalty.csv" in links and "runs.csv" in links
    for link in links:
        assert not link.startswith("/") and (out / link).is_file(), link
    assert "- sweep `cora/cora_levels` (basic sweeper): 12 expected jobs, 12 finished" in text


def test_duplicates_are_merged_and_said_so(reports):
    text = (reports["cora"] / "report.md").read_text()
    assert "42 runs (42 finished) in 12 arms, 2 sweeps, 6 duplicates merged" in text
    assert "Duplicates merged: 6 run directories repeat the effective config and seed of another" in text
    assert ("- `cora/cora_penalty/18_arm=real8,seed=0,loss.delay=20,loss.ramp=20` (finished) = "
            "`cora/cora_levels/0_arm=real8,seed=0` (finished, kept)") in text
    t2 = read_csv(reports["cora"] / "table2_cora_levels.csv")
    assert t2["real model.hidden=8"]["n"] == "3" and t2["real model.hidden=8"]["duplicates_merged"] == "3"
    runs = read_csv(reports["cora"] / "runs.csv")  # keyed by arm: the last row of each
    assert runs["real model.hidden=8"]["duplicate_of"].startswith("cora_levels/")


def test_partial_sweep_says_what_is_missing(sweeps, tmp_path):
    sweep = tmp_path / "sweep"
    shutil.copytree(sweeps["levels"], sweep)
    interrupted = sweep / "11_arm=m2_wide,seed=2"
    (interrupted / "metrics.json").unlink()
    gone = sweep / "4_arm=m16,seed=1"
    gone_overrides = yaml.safe_load((gone / ".hydra" / "overrides.yaml").read_text())
    shutil.rmtree(gone)
    out = tmp_path / "report"
    text = build_report(collect(sweep), out).read_text()
    assert "PARTIAL: 1 unfinished, 1 never started (of 12 expected jobs)" in text and str(tmp_path) not in text
    assert "12 expected jobs, 10 finished, 1 unfinished, 1 never started" in text
    rows = len((interrupted / "train.csv").read_text().splitlines()) - 1
    assert f"- `sweep/{interrupted.name}`: {rows} rows of train.csv" in text
    assert gone_overrides[-1].startswith("data.root=/")  # where the data was: not on the page
    assert "- `sweep` #4: arm=m16 seed=1\n" in text
    table = read_csv(out / "table2_cora_levels.csv")
    kept = json.loads((sweep / "3_arm=m16,seed=0" / "metrics.json").read_text())
    assert table["M=16"]["n"] == "2" and table["M=16"]["seeds"] == "0 2"
    wide = table["m2_wide"]
    assert wide["n"] == "2" and wide["unfinished"] == "1"
    assert "| m2_wide | 2 (+1 unfinished) |" in text
    single = read_csv(out / "runs.csv")
    assert set(single) == {"real", "M=16", "m2_wide", "M=2"}
    assert kept["val_acc"] in [json.loads(p.read_text())["val_acc"] for p in sweep.glob("3_*/metrics.json")]
    assert_png(out / "fig5_cora_curves.png")  # the unfinished run's train.csv still draws


def test_an_unfinished_duplicate_of_a_finished_run_leaves_the_report_complete(sweeps, tmp_path):
    shutil.copytree(sweeps["cora"], tmp_path / "cora")
    (tmp_path / "cora" / "cora_penalty" / "18_arm=real8,seed=0,loss.delay=20,loss.ramp=20" / "metrics.json").unlink()
    text = build_report(collect(tmp_path / "cora"), tmp_path / "out").read_text()
    assert "Status: **complete" in text and "PARTIAL" not in text
    assert "`cora/cora_penalty/18_arm=real8,seed=0,loss.delay=20,loss.ramp=20` (unfinished) = " in text
    assert "30 expected jobs, 29 finished, 1 unfinished" in text  # the sweep itself is short of one


def test_a_task_and_channel_the_report_never_heard_of(reports):
    out = reports["swarm"]
    text = (out / "report.md").read_text()
    assert "## swarm: all metrics by arm" in text
    assert "| | pigeon post r=5 model.width=64 | pigeon post r=5 model.width=32 |" not in text  # 2 keys: not turned
    assert "| arm | n | score | distance_left |" in text
    row = read_csv(out / "swarm_metrics.csv")["pigeon post r=5 model.width=64"]
    assert float(row["score_mean"]) == pytest.approx(0.1 * 0.5 + 0.64) and row["n"] == "2"
    assert "swarm_curves.png" in _links(text)
    assert_png(out / "swarm_curves.png")
    assert "against its first column (step)" in text


def test_record_stamps_the_machine_and_the_page_shows_it(tmp_path, monkeypatch):
    from dcomm.runs import machine, record

    m = machine()
    assert m["cores"] and m["platform"] and "cpu" in m
    over = ["arm=m2", "seed=0"]
    run_dir = write_run(tmp_path / "run", compose(over), over)
    (run_dir / "run_info.json").unlink()
    monkeypatch.setattr("dcomm.runs.package_versions", lambda: {"torch": "9.9"})
    info = record(run_dir, compose(over), overrides=over, override_dirname="arm=m2,seed=0", group=None,
                  job={"name": "x", "mode": "RUN", "num": None}, resumed=False)
    session = info["sessions"][0]
    assert session["machine"] == m | {k: v for k, v in session["machine"].items() if k == "torch_threads"}
    text = build_report(collect(run_dir), tmp_path / "out").read_text()
    commit = session["git"]["commit"]
    if commit:
        assert f"`{commit}`" in text
    assert f"- **Machine**: `{session['host']}`: {m['cpu']}" in text
    assert "- **Torch threads**: 1 (train.threads)" in text
