"""examples/relay_task/report.py: a plugin task's own report page, from tiny relay runs trained in-process."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from report_synth import assert_png, read_csv

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
ARMS = {"m4": ["channel=discrete", "channel.levels=4"], "m2": ["channel=discrete", "channel.levels=2"]}


@pytest.fixture(scope="module")
def relay_runs(tmp_path_factory) -> Path:
    """Two arms (M=4, M=2), seeds 0 and 1, 40 steps each."""
    from hydra import compose, initialize_config_dir

    mp = pytest.MonkeyPatch()
    mp.syspath_prepend(str(EXAMPLES))
    mp.setenv("DCOMM_PLUGINS", "relay_task")
    from dcomm.config import CONF_DIR, register_schemas, to_objects
    from dcomm.runner import run

    register_schemas()
    import relay_task  # noqa: F401  (registers the task)

    root = tmp_path_factory.mktemp("relay")
    with initialize_config_dir(str(CONF_DIR), version_base="1.3"):
        for arm, over in ARMS.items():
            objs = to_objects(compose("config", overrides=[
                "task=relay", *over, "train.steps=40", "train.eval_every=20", "train.threads=1", "logger=csv"]))
            for seed in (0, 1):
                run(objs, root / f"{arm}_s{seed}", seed=seed)
    yield root
    mp.undo()


def test_the_relay_page_has_its_table_and_figure(relay_runs, tmp_path):
    from dcomm.report.collect import collect
    from dcomm.report.document import build_report
    from dcomm.report.stats import mean_ci

    text = build_report(collect(relay_runs), tmp_path / "out").read_text()
    assert "## relay: accuracy and bits per message" in text and "## relay: all metrics by arm" not in text
    assert "[relay_metrics.csv](relay_metrics.csv) (all metrics)" in text
    assert_png(tmp_path / "out" / "relay_accuracy_vs_bits.png")
    assert "](relay_accuracy_vs_bits.png)" in text
    table = read_csv(tmp_path / "out" / "relay_accuracy_bits.csv")
    assert set(table) == {"M=4", "M=2"}
    assert f"| M=4 | 2 | {float(table['M=4']['accuracy_mean']):.3f}" in text
    for label, arm in (("M=4", "m4"), ("M=2", "m2")):
        ms = [json.loads((relay_runs / f"{arm}_s{s}" / "metrics.json").read_text()) for s in (0, 1)]
        row = table[label]
        assert row["n"] == "2" and row["seeds"] == "0 1"
        for key in ("accuracy", "payload_bits_per_message", "framed_bits_per_message"):
            s = mean_ci([m[key] for m in ms])
            assert float(row[f"{key}_mean"]) == pytest.approx(s.mean, rel=1e-12)
            assert float(row[f"{key}_ci95"]) == pytest.approx(s.ci, rel=1e-9, abs=1e-15)
