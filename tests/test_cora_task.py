"""The Cora task end to end: determinism, metrics, and (slow) the learning targets."""

from __future__ import annotations

import json

import pytest
from hydra import compose, initialize_config_dir

from dcomm.cli import CONF_DIR
from dcomm.config import register_schemas, to_objects
from dcomm.tasks.cora import run


def _objs(tmp_path, *overrides):
    register_schemas()
    with initialize_config_dir(str(CONF_DIR), version_base="1.3"):
        cfg = compose("config", overrides=[f"data.root={tmp_path / 'data'}", "train.log_every=0", *overrides])
    return to_objects(cfg)


def test_same_seed_gives_identical_metrics(tmp_path):
    objs = _objs(tmp_path, "train.epochs=4", "channel.levels=8")
    a = run(objs, tmp_path / "a", seed=3)
    b = run(objs, tmp_path / "b", seed=3)
    c = run(objs, tmp_path / "c", seed=4)
    keys = ("val_acc", "test_acc", "expected_bits_per_edge", "payload_bits_per_edge", "wire_bits_per_edge")
    assert [a[k] for k in keys] == [b[k] for k in keys]
    assert (tmp_path / "a" / "train.csv").read_text() == (tmp_path / "b" / "train.csv").read_text()
    assert (tmp_path / "a" / "train.csv").read_text() != (tmp_path / "c" / "train.csv").read_text()
    saved = json.loads((tmp_path / "a" / "metrics.json").read_text())
    assert saved["val_acc"] == a["val_acc"]


def test_bits_accounting_is_consistent(tmp_path):
    m = run(_objs(tmp_path, "train.epochs=2", "channel.levels=16"), tmp_path / "r", seed=0)
    assert m["edges"] == 10556 and m["elements_per_edge"] == 8 * 8 + 7
    # measured payload of one dither draw is close to the exact expectation
    assert abs(m["payload_bits_per_edge"] - m["expected_bits_per_edge"]) < 0.02 * m["expected_bits_per_edge"]
    # Elias-gamma framing: wire = 2 * payload + elements per edge (+ header, padding)
    assert m["wire_bits_per_edge"] == pytest.approx(2 * m["payload_bits_per_edge"] + 71, abs=0.05)
    real = run(_objs(tmp_path, "train.epochs=1", "channel=real"), tmp_path / "real", seed=0)
    assert real["payload_bits_per_edge"] == real["wire_bits_per_edge"] == 32 * 71


@pytest.mark.slow
def test_penalty_shortens_messages(tmp_path):
    """With the normalized sender, a length penalty cuts the bits per edge several-fold."""
    base = run(_objs(tmp_path, "model.norm=true", "loss.lam=0"), tmp_path / "l0", seed=0)
    pen = run(_objs(tmp_path, "model.norm=true", "loss.lam=0.3"), tmp_path / "l1", seed=0)
    assert pen["expected_bits_per_edge"] < 0.5 * base["expected_bits_per_edge"]
    assert pen["test_acc"] > 0.7


@pytest.mark.slow
def test_real_and_discrete_reach_gat_accuracy(tmp_path):
    real = run(_objs(tmp_path, "channel=real"), tmp_path / "real", seed=0)
    disc = run(_objs(tmp_path, "channel.levels=16"), tmp_path / "m16", seed=0)
    assert real["test_acc"] > 0.80
    assert disc["test_acc"] > real["test_acc"] - 0.03
