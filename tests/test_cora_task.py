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


def test_delayed_penalty_selects_among_epochs_at_full_lambda(tmp_path):
    objs = _objs(tmp_path, "train.epochs=8", "train.patience=0", "loss.lam=0.1", "loss.delay=3", "loss.ramp=2")
    m = run(objs, tmp_path / "r", seed=0)
    rows = (tmp_path / "r" / "train.csv").read_text().splitlines()[1:]
    assert len(rows) == 8 and m["epochs_run"] == 8
    # the weight of epoch e's step is weight(e - 1): full (0.1) from epoch 6 on
    assert [objs["loss"].weight(e - 1) for e in range(1, 9)] == [0, 0, 0, 0, 0.05, 0.1, 0.1, 0.1]
    val = [float(r.split(",")[6]) for r in rows]
    assert m["best_epoch"] >= 6 and m["val_acc"] == pytest.approx(max(val[5:]), abs=1e-6)


def test_schedule_longer_than_training_is_a_config_error(tmp_path):
    from dcomm.config import ConfigError

    with pytest.raises(ConfigError, match=r"loss.delay \+ loss.ramp \(200\) must be < train.epochs \(150\)"):
        _objs(tmp_path, "train.epochs=150", "loss.lam=0.1", "loss.delay=100", "loss.ramp=100")
    _objs(tmp_path, "train.epochs=150", "loss.lam=0", "loss.delay=100", "loss.ramp=100")  # no penalty: fine


def test_saved_model_reproduces_the_selected_epoch(tmp_path):
    import torch

    from dcomm.channels import build_channel
    from dcomm.checkpoint import MODEL_FILE, load_checkpoint, set_channel_state
    from dcomm.data import load_planetoid
    from dcomm.gnn import ChannelGAT
    from dcomm.tasks.cora import evaluate

    objs = _objs(tmp_path, "train.epochs=6", "channel.levels=4")
    m = run(objs, tmp_path / "r", seed=1)
    state = load_checkpoint(tmp_path / "r" / MODEL_FILE, "cora")
    data = load_planetoid("Cora", objs["data"].root, objs["data"].seed_dir, objs["data"].verify)[0]
    channel = build_channel(objs["channel"])
    set_channel_state(channel, state["channel"])
    model = ChannelGAT(data.num_features, 7, channel, objs["model"])
    model.load_state_dict(state["model"])
    ev = evaluate(model, data)
    assert (ev.val_acc, ev.test_acc) == pytest.approx((m["val_acc"], m["test_acc"]), abs=1e-9)
    assert torch.equal(model.conv1.lin.weight, state["model"]["conv1.lin.weight"])


@pytest.mark.slow
def test_penalty_shortens_messages(tmp_path):
    """With the plain sender (receiver_offset 0), lambda = 0.1 cuts the bits per edge by a third or more."""
    base = run(_objs(tmp_path, "loss.lam=0"), tmp_path / "l0", seed=0)
    pen = run(_objs(tmp_path, "loss.lam=0.1"), tmp_path / "l1", seed=0)
    assert pen["expected_bits_per_edge"] < 0.75 * base["expected_bits_per_edge"]
    assert pen["test_acc"] > 0.80


@pytest.mark.slow
def test_real_and_discrete_reach_gat_accuracy(tmp_path):
    real = run(_objs(tmp_path, "channel=real"), tmp_path / "real", seed=0)
    disc = run(_objs(tmp_path, "channel.levels=16"), tmp_path / "m16", seed=0)
    assert real["test_acc"] > 0.80
    assert disc["test_acc"] > real["test_acc"] - 0.03
