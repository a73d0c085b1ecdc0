"""The coded accountings of Cora runs (Huffman, entropy-coded): Tables 2/3 columns and Fig. 7 (its frontier named)."""

from __future__ import annotations

import json
import math
import statistics
from pathlib import Path

import pytest
from matplotlib.axes import Axes

from dcomm.report.arms import Arm, group
from dcomm.report.collect import collect
from dcomm.report.document import build_report
from dcomm.tasks.cora.bits_figures import ACCOUNTINGS, fig_accounting, frontier

from report_synth import assert_png, cora_values, read_csv, write_sweep

CODED = ("huffman_bits_per_edge", "entropy_bits_per_edge", "rate_bits_per_edge", "prior_bits")
ACC = {"real": 0.80, 16: 0.795, 2: 0.70}  # mean test accuracy: M=16 within a point of real, M=2 not


def coded_values(cfg: dict) -> dict:
    """As :func:`cora_values`, with the coded accountings for channels that send symbols."""
    out = cora_values(cfg)
    ch, seed = cfg["channel"], cfg["seed"]
    out["test_acc"] = ACC["real" if ch["name"] == "real" else ch["levels"]] + 0.002 * (seed - 1)
    if ch["name"] != "real":
        out |= {"huffman_bits_per_edge": 0.6 * out["payload_bits_per_edge"] + seed,
                "entropy_bits_per_edge": 0.5 * out["payload_bits_per_edge"] + seed,
                "rate_bits_per_edge": 0.45 * out["payload_bits_per_edge"], "prior_bits": 2048.0}
    else:
        out["payload_bits_per_edge"] = out["framed_bits_per_edge"] = 2272.0
    return out


@pytest.fixture(scope="module")
def coded(tmp_path_factory) -> tuple[Path, Path]:
    """(sweep, its report): a real arm and two discrete arms that carry the coded accountings."""
    root = tmp_path_factory.mktemp("coded")
    sweep = root / "cora_coded"
    write_sweep(sweep, {"arm": "real8,m16,m2", "seed": "0,1,2"}, values=coded_values)
    build_report(collect(sweep), root / "report")
    return sweep, root / "report"


def _md_rows(text: str, title: str) -> tuple[list[str], dict[str, list[str]]]:
    """(header, {arm: cells}) of the Markdown table under ``## title``."""
    lines = text.split(f"## {title}\n\n", 1)[1].split("\n\n", 1)[0].splitlines()
    cells = [[c.strip() for c in line.strip("|").split(" | ")] for line in lines]
    return cells[0], {row[0]: row for row in cells[2:]}


def test_tables_show_the_coded_accountings_and_a_dash_without_them(coded):
    sweep, out = coded
    text = (out / "report.md").read_text()
    head, rows = _md_rows(text, "Table 2: Cora accuracy by channel and message levels M")
    i = head.index("framed bits/edge")
    assert head[i + 1:i + 3] == ["Huffman bits/edge", "entropy-coded bits/edge"]
    assert rows["real"][i + 1:i + 3] == ["–", "–"]
    ms = [json.loads(p.read_text()) for p in sorted(sweep.rglob("metrics.json"))]
    m16 = [m for m in ms if m["levels"] == 16]
    for j, key in ((i + 1, "huffman_bits_per_edge"), (i + 2, "entropy_bits_per_edge")):
        assert rows["M=16"][j].startswith(f"{statistics.mean(m[key] for m in m16):.1f} ± ")
    table = read_csv(out / "table2_cora_levels.csv")
    for key in CODED:
        assert table["real"][f"{key}_mean"] == "" and table["real"][f"{key}_ci95"] == ""
        assert float(table["M=16"][f"{key}_mean"]) == pytest.approx(statistics.mean(m[key] for m in m16))
    assert math.isclose(float(table["M=2"]["prior_bits_mean"]), 2048.0)
    runs = read_csv(out / "runs.csv")  # the last run of each arm
    assert runs["real"]["entropy_bits_per_edge"] == "" and float(runs["M=16"]["entropy_bits_per_edge"]) > 0


def test_fig7_is_drawn_and_on_the_page(coded):
    _, out = coded
    text = (out / "report.md").read_text()
    assert_png(out / "fig7_acc_vs_accounting.png")
    assert "## Fig. 7: accuracy against bits per edge, by accounting" in text
    assert "](fig7_acc_vs_accounting.png)" in text
    assert "not uniquely decodable" in text and "`prior_bits`" in text and "real − 1 point" in text


def test_fig7_marks_the_cheapest_arm_within_a_point_of_real_and_names_the_frontier(coded, tmp_path, monkeypatch):
    sweep, _ = coded
    marked: list[str] = []
    original = Axes.annotate

    def annotate(self, text, *args, **kw):
        marked.append(text)
        return original(self, text, *args, **kw)

    monkeypatch.setattr(Axes, "annotate", annotate)
    f = fig_accounting(group(collect(sweep).runs), tmp_path)
    assert f is not None and f.path == tmp_path / "fig7_acc_vs_accounting.png"
    assert_png(f.path)
    ringed = [t.split("\n")[0] for t in marked if "\n" in t]
    assert ringed == ["M=16"] * len(ACCOUNTINGS)  # one mark a panel: fewer bits than real, within a point of it
    # M=2 (fewest bits), M=16 (ringed) and real (most accurate) are the frontier in every panel: all named
    assert sorted(t for t in marked if "\n" not in t) == sorted(["M=2", "real"] * len(ACCOUNTINGS))
    assert "frontier" in f.caption


def _arm(label: str) -> Arm:
    return Arm(key=label, task="cora", channel="discrete", channel_label=label, config={}, runs=[], label=label)


def test_the_frontier_is_the_arms_no_other_beats_on_bits_and_accuracy():
    a, b, c, d, e = (_arm(x) for x in "abcde")
    points = [(a, 100.0, 0.80), (b, 50.0, 0.78), (c, 60.0, 0.77), (d, 10.0, 0.60), (e, 100.0, 0.79)]
    # c: b has fewer bits and more accuracy; e: a has as many bits and more accuracy
    assert [p[0].label for p in frontier(points)] == ["d", "b", "a"]
    assert frontier([(c, 60.0, 0.77), (c, 60.0, 0.77)]) == [(c, 60.0, 0.77)] * 2  # ties both stay
    assert frontier([]) == []


def test_fig7_needs_entropy_coded_runs(sweeps, coded, tmp_path):
    sweep, _ = coded
    assert fig_accounting(group(collect(sweeps["levels"]).runs), tmp_path) is None
    assert not (tmp_path / "fig7_acc_vs_accounting.png").exists()
    arms = group(collect(sweep).runs)
    for a in arms:  # Huffman but no entropy coder (no learned prior): still none
        for r in a.finished:
            r.metrics.pop("entropy_bits_per_edge", None)
    assert fig_accounting(arms, tmp_path) is None
    assert "fig7_acc_vs_accounting" not in (Path(build_report(collect(sweeps["levels"]), tmp_path / "r"))
                                            .read_text())
