"""The Cora task (``dcomm.tasks.cora``) through the runner: determinism, bits accounting, model selection
under a delayed penalty, the saved model; evaluation under the channel's replay; early stopping;
(slow) the learning targets."""

from __future__ import annotations

import csv
import json
from types import SimpleNamespace

import pytest
import torch
import torch.nn.functional as F

from dcomm.channels import DiscreteChannel, build_channel
from dcomm.bits import ans as entropy
from dcomm.channels.discrete import DiscreteChannelConfig
from dcomm.channels.real import RealChannelConfig
from dcomm.checkpoint import MODEL_FILE, load_checkpoint
from dcomm.config import ConfigError
from dcomm.data import load_planetoid
from dcomm.gnn import ChannelGAT, GATConfig
from dcomm.runner import run
from dcomm.tasks.cora import EVAL_SEED, CoraTask, EarlyStopping, EvalResult, evaluate, measure_bits, train_epoch

TINY = ("train.log_every=0",)


@pytest.fixture
def objs(compose, seed_dir):
    return lambda *overrides: compose(*TINY, f"data.seed_dir={seed_dir}", *overrides)


def test_same_seed_gives_identical_metrics(tmp_path, objs):
    o = objs("train.epochs=4", "channel.levels=8", "model.heads=2")
    a = run(o, tmp_path / "a", seed=3)
    b = run(o, tmp_path / "b", seed=3)
    c = run(o, tmp_path / "c", seed=4)
    keys = ("val_acc", "test_acc", "expected_bits_per_edge", "payload_bits_per_edge", "framed_bits_per_edge")
    assert [a[k] for k in keys] == [b[k] for k in keys]
    assert (tmp_path / "a" / "train.csv").read_text() == (tmp_path / "b" / "train.csv").read_text()
    assert (tmp_path / "a" / "train.csv").read_text() != (tmp_path / "c" / "train.csv").read_text()
    saved = json.loads((tmp_path / "a" / "metrics.json").read_text())
    assert saved["val_acc"] == a["val_acc"]


def test_bits_accounting_is_consistent(tmp_path, objs):
    m = run(objs("train.epochs=2", "channel.levels=16"), tmp_path / "r", seed=0)
    assert m["edges"] == 10556 and m["elements_per_edge"] == 8 * 8 + 7
    # measured payload of one dither draw is close to the exact expectation
    assert abs(m["payload_bits_per_edge"] - m["expected_bits_per_edge"]) < 0.02 * m["expected_bits_per_edge"]
    # Elias-gamma framing: wire = 2 * payload + elements per edge (+ header, padding)
    assert m["framed_bits_per_edge"] == pytest.approx(2 * m["payload_bits_per_edge"] + 71, abs=0.05)
    assert m["channel"] == "discrete" and m["levels"] == 16 and m["channel_label"] == "M=16"
    real = run(objs("train.epochs=1", "channel=real"), tmp_path / "real", seed=0)
    assert real["payload_bits_per_edge"] == real["framed_bits_per_edge"] == 32 * 71
    assert real["channel_label"] == "real" and real["levels"] is None


def test_delayed_penalty_selects_among_epochs_at_full_lambda(tmp_path, objs):
    o = objs("train.epochs=8", "train.patience=0", "loss.lam=0.1", "loss.delay=3", "loss.ramp=2", "model.heads=2")
    m = run(o, tmp_path / "r", seed=0)
    rows = (tmp_path / "r" / "train.csv").read_text().splitlines()[1:]
    assert len(rows) == 8 and m["epochs_run"] == 8
    # the weight of epoch e's step is weight(e - 1): full (0.1) from epoch 6 on
    assert [o["loss"].weight(e - 1) for e in range(1, 9)] == [0, 0, 0, 0, 0.05, 0.1, 0.1, 0.1]
    val = [float(r["val_acc"]) for r in csv.DictReader((tmp_path / "r" / "train.csv").open())]
    assert m["best_epoch"] >= 6 and m["val_acc"] == pytest.approx(max(val[5:]), abs=1e-6)


def test_schedule_longer_than_training_is_a_config_error(objs):
    with pytest.raises(ConfigError, match=r"loss.delay \+ loss.ramp \(200\) must be < train.epochs \(150\)"):
        objs("train.epochs=150", "loss.lam=0.1", "loss.delay=100", "loss.ramp=100")
    objs("train.epochs=150", "loss.lam=0", "loss.delay=100", "loss.ramp=100")  # no penalty: fine


def test_a_model_that_is_not_a_graph_model_is_a_config_error(objs):
    with pytest.raises(ConfigError, match=r"task=cora trains a graph model \(model=gat \| gcn \| sage\); "
                                          r"got model=ffcomm"):
        objs("model=ffcomm")


@pytest.mark.parametrize("model, elements", [("gcn", 16 + 7), ("sage", 16 + 16)])
def test_gcn_and_sage_runs_train_and_count_their_links_like_the_gat(tmp_path, objs, model, elements):
    m = run(objs(f"model={model}", "train.epochs=2", "channel.levels=16"), tmp_path / "r", seed=0)
    assert m["edges"] == 10556 and m["elements_per_edge"] == elements
    assert m["framed_bits_per_edge"] == pytest.approx(2 * m["payload_bits_per_edge"] + elements, abs=0.05)
    assert m["config"]["model"]["name"] == model and "entropy_bits_per_edge" in m


def test_saved_model_reproduces_the_selected_epoch(tmp_path, objs):
    o = objs("train.epochs=6", "channel.levels=4", "model.heads=2")
    m = run(o, tmp_path / "r", seed=1)
    state = load_checkpoint(tmp_path / "r" / MODEL_FILE, "cora")
    assert set(state) == {"version", "kind", "model", "channel"} and state["kind"] == "cora"
    data = load_planetoid("Cora", o["data"].root, o["data"].seed_dir, o["data"].verify)[0]
    channel = build_channel(o["channel"])
    channel.set_state(state["channel"])
    model = ChannelGAT(data.num_features, 7, channel, o["model"])
    model.load_state_dict(state["model"])
    ev = evaluate(model, data, channel)
    assert (ev.val_acc, ev.test_acc) == pytest.approx((m["val_acc"], m["test_acc"]), abs=1e-9)
    assert torch.equal(model.conv1.lin.weight, state["model"]["conv1.lin.weight"])


# -- evaluation, bits, early stopping (a small random graph) -------------------------------------------
def _graph(n: int = 60, classes: int = 3):
    g = torch.Generator().manual_seed(0)
    x = torch.randn(n, 10, generator=g)
    ei = torch.randint(0, n, (2, 240), generator=g)
    y = torch.randint(0, classes, (n,), generator=g)
    masks = torch.zeros(3, n, dtype=torch.bool)
    masks[0, :20], masks[1, 20:40], masks[2, 40:] = True, True, True
    return SimpleNamespace(x=x, edge_index=ei, y=y, train_mask=masks[0], val_mask=masks[1], test_mask=masks[2])


def _gat_cfg(**kw) -> GATConfig:
    return GATConfig(**{"name": "gat", "hidden": 4, "heads": 2, "out_heads": 1, "dropout": 0.6, "dither": "edge",
                        "sender_gain": 10.0, "bias_gain": 20.0, "bias_init": 0.0, "receiver_gain": 1.0,
                        "receiver_offset": 0.0, **kw})


@pytest.mark.parametrize("seed", [None, 7])
def test_two_evaluations_in_a_row_see_the_same_dither(seed):
    """evaluate() replays one draw of the channel's randomness (EVAL_SEED), also with channel.seed set
    (the fix: before, the shared-noise stream moved on between evaluations), and leaves torch's global
    generator and the channel's training stream where they were."""
    data = _graph()
    channel = build_channel(DiscreteChannelConfig(levels=4, seed=seed))
    torch.manual_seed(0)
    model = ChannelGAT(10, 3, channel, _gat_cfg())
    rng, state = torch.get_rng_state(), channel.get_state()
    first = evaluate(model, data, channel)
    sent = model.conv1.messages.sent.clone()
    second = evaluate(model, data, channel)
    assert first == second and torch.equal(model.conv1.messages.sent, sent)
    assert torch.equal(torch.get_rng_state(), rng) and channel.get_state() == state
    with channel.replay(EVAL_SEED + 1):
        model(data.x, data.edge_index)
    assert not torch.equal(model.conv1.messages.sent, sent)  # another replay seed, another draw
    bits = measure_bits(model, data, channel)
    assert bits == measure_bits(model, data, channel)
    assert bits["edges"] == int((data.edge_index[0] != data.edge_index[1]).sum())
    assert bits["elements_per_edge"] == 2 * 4 + 3


def test_train_epoch_keeps_the_penalty_out_of_the_graph_at_lam_0():
    data = _graph()
    torch.manual_seed(0)
    model = ChannelGAT(10, 3, DiscreteChannel(8), _gat_cfg())
    opt = torch.optim.SGD(model.parameters(), lr=0.0)  # a zero step: only the gradients matter
    loss, task_loss, penalty, rate = train_epoch(model, opt, data, lam=0.0)
    assert loss == task_loss and penalty > 0 and rate == pytest.approx(3.0)  # uniform prior over 8 levels
    bias_grad = model.conv1.codec.bias.grad.clone()
    for lam, weight in ((1.0, 0.0), (0.0, 1.0)):  # the penalty, then the rate term, pushes on the bias
        torch.manual_seed(0)
        model2 = ChannelGAT(10, 3, DiscreteChannel(8), _gat_cfg())
        for conv in (model2.conv1, model2.conv2):  # a skewed prior: a uniform one gives the rate no slope
            conv.codec.prior.fit_counts(torch.arange(8.0).expand(*conv.codec.prior.shape, 8) * 10)
        loss2, task2, pen2, rate2 = train_epoch(model2, torch.optim.SGD(model2.parameters(), lr=0.0), data,
                                                lam=lam, rate=weight)
        assert task2 == task_loss and loss2 == pytest.approx(task2 + lam * pen2 + weight * rate2)
        assert not torch.equal(model2.conv1.codec.bias.grad, bias_grad)


def test_early_stopping_waits_for_neither_accuracy_nor_loss_to_improve():
    stop = EarlyStopping(patience=2)
    evs = [EvalResult(1.0, 0.5, 0, 0), EvalResult(0.9, 0.4, 0, 0),  # loss improved
           EvalResult(0.95, 0.45, 0, 0), EvalResult(0.95, 0.5, 0, 0)]  # neither, twice
    assert [stop.stop(e) for e in evs] == [False, False, False, True]
    never = EarlyStopping(patience=0)
    assert not any(never.stop(EvalResult(1.0, 0.1, 0, 0)) for _ in range(50))


def test_task_state_round_trip(tmp_path, objs):
    o = objs("train.epochs=3", "model.heads=2")
    torch.manual_seed(0)
    task = CoraTask.from_config(o, seed=0)
    assert (task.total, task.unit, task.describe()) == (3, "epoch", "cora M=16")
    row = task.train_iteration()
    assert row["epoch"] == 1 and set(row) == set(CoraTask.fields)
    state = task.state_dict()
    assert state["epoch"] == 1 and state["channel"] == {}
    torch.manual_seed(0)
    other = CoraTask.from_config(o, seed=0)
    other.load_state_dict(state)
    assert (other.epoch, other.position, other.iteration, other.best["epoch"]) == (1, 1, 1, task.best["epoch"])
    assert all(torch.equal(a, b) for a, b in zip(other.model.state_dict().values(), task.model.state_dict().values()))


@pytest.mark.slow
def test_penalty_shortens_messages(tmp_path, objs):
    """With the plain sender (receiver_offset 0), lambda = 0.1 cuts the bits per edge by a third or more."""
    base = run(objs("loss.lam=0"), tmp_path / "l0", seed=0)
    pen = run(objs("loss.lam=0.1"), tmp_path / "l1", seed=0)
    assert pen["expected_bits_per_edge"] < 0.75 * base["expected_bits_per_edge"]
    assert pen["test_acc"] > 0.80


@pytest.mark.slow
def test_real_and_discrete_reach_gat_accuracy(tmp_path, objs):
    real = run(objs("channel=real"), tmp_path / "real", seed=0)
    disc = run(objs("channel.levels=16"), tmp_path / "m16", seed=0)
    assert real["test_acc"] > 0.80
    assert disc["test_acc"] > real["test_acc"] - 0.03


def test_measure_bits_reports_every_accounting_and_the_rate_term_shortens_the_entropy_coded_stream():
    """Each accounting is measured on decoded streams; entropy-coded bits track the prior's rate
    (within the header and the coder's rounding); training with loss.rate lowers them."""
    data = _graph(200)
    data.edge_index = torch.randint(0, 200, (2, 2000), generator=torch.Generator().manual_seed(1))
    result = {}
    for weight in (0.0, 1.0):
        torch.manual_seed(0)
        model = ChannelGAT(10, 3, DiscreteChannel(8), _gat_cfg())
        opt = torch.optim.Adam(model.parameters(), lr=0.01)
        for _ in range(60):
            train_epoch(model, opt, data, lam=0.0, rate=weight)
        bits = measure_bits(model, data, model.conv1.channel)
        overhead = 2 * entropy.HEADER_BITS / bits["edges"]
        # at most 1% over the rate; ANS may code a little under it (its empty start state codes a
        # leading run of symbol 0 for free)
        assert 0.9 * bits["rate_bits_per_edge"] <= bits["entropy_bits_per_edge"] <= 1.01 * bits["rate_bits_per_edge"] + overhead
        assert bits["prior_bits"] == 32 * 7 * (2 * 4 + 3)
        assert bits["entropy_bits_per_edge"] < bits["framed_bits_per_edge"]
        assert model.conv1.codec.prior.updates == 60
        result[weight] = bits["entropy_bits_per_edge"]
    assert result[1.0] < 0.8 * result[0.0]
    real = ChannelGAT(10, 3, build_channel(RealChannelConfig()), _gat_cfg())
    assert "entropy_bits_per_edge" not in measure_bits(real, data, real.conv1.channel)


@pytest.mark.parametrize("overrides, message", [
    (("loss.rate=0.1", "channel=real"), "loss.rate needs a channel whose symbols a prior can model"),
    (("model.prior=dithered", "channel=gumbel"), "model.prior=dithered needs a dithered quantizer"),
    (("model.prior=dithered", "channel.dither=none"), "model.prior=dithered needs a dithered quantizer"),
    (("model.prior=side", "channel=gumbel"), "model.prior=side needs a dithered quantizer"),
    (("model.prior=side", "model.prior_contexts=0"), "model.prior_contexts must be an integer >= 1, got 0"),
])
def test_rate_and_prior_need_a_channel_that_can_carry_them(objs, overrides, message):
    with pytest.raises(ConfigError, match=message):
        objs(*overrides)


def _fit_priors(model, data) -> None:
    """Fit every layer's prior at once to the sender outputs of the evaluations' forward."""
    model.eval()
    with torch.no_grad(), model.conv1.channel.replay(EVAL_SEED):
        model(data.x, data.edge_index)
    for m in model.messages():
        m.prior.updates.zero_()
        m.prior.update(m.channel, m.sender, m.context)


def test_the_side_prior_codes_a_homophilous_graphs_messages_in_fewer_bits_decoded_and_checked():
    """The same trained GAT measured under the dithered prior and under the side prior (each fitted at
    once to the evaluation's sender outputs, as long training would leave it): neighbours share a
    class, so the receiver's own value predicts what it is sent."""
    g = torch.Generator().manual_seed(3)
    n, classes = 300, 3
    y = torch.randint(0, classes, (n,), generator=g)
    x = torch.randn(n, 10, generator=g) + 2.0 * F.one_hot(y, 10).float()
    src = torch.randint(0, n, (6000,), generator=g)
    dst = torch.empty_like(src)
    for c in range(classes):  # every edge joins two nodes of one class
        members, edges = torch.nonzero(y == c).flatten(), torch.nonzero(y[src] == c).flatten()
        dst[edges] = members[torch.randint(len(members), (len(edges),), generator=g)]
    keep = src != dst
    masks = torch.zeros(3, n, dtype=torch.bool)
    masks[0, :100], masks[1, 100:200], masks[2, 200:] = True, True, True
    data = SimpleNamespace(x=x, edge_index=torch.stack([src[keep], dst[keep]]), y=y, train_mask=masks[0],
                           val_mask=masks[1], test_mask=masks[2])
    torch.manual_seed(0)
    model = ChannelGAT(10, classes, DiscreteChannel(8), _gat_cfg(prior="dithered"))
    opt = torch.optim.Adam(model.parameters(), lr=0.01)
    for _ in range(40):
        train_epoch(model, opt, data, lam=0.0)
    side = ChannelGAT(10, classes, DiscreteChannel(8), _gat_cfg(prior="side", prior_contexts=4))
    state = {k: v for k, v in model.state_dict().items() if ".prior." not in k}
    assert not side.load_state_dict(state, strict=False).unexpected_keys
    for m in (model, side):
        _fit_priors(m, data)
    plain_bits, side_bits = (measure_bits(m, data, m.conv1.channel) for m in (model, side))
    assert plain_bits["payload_bits_per_edge"] == side_bits["payload_bits_per_edge"]  # the same symbols
    overhead = 2 * entropy.HEADER_BITS / side_bits["edges"]
    assert side_bits["entropy_bits_per_edge"] <= 1.01 * side_bits["rate_bits_per_edge"] + overhead
    assert side_bits["entropy_bits_per_edge"] < 0.9 * plain_bits["entropy_bits_per_edge"]
    assert side_bits["prior_bits"] == 4 * plain_bits["prior_bits"]


def test_a_rate_prior_trains_as_that_prior_would_while_the_coder_codes_with_its_own():
    """model.prior=side model.rate_prior=dithered: the same parameters as training under the dithered
    prior (the side prior is only fitted), coded under the side prior."""
    data = _graph(200)
    models = {}
    for kw in ({"prior": "dithered"}, {"prior": "side", "rate_prior": "dithered", "prior_contexts": 4}):
        torch.manual_seed(0)
        model = ChannelGAT(10, 3, DiscreteChannel(8), _gat_cfg(**kw))
        opt = torch.optim.Adam(model.parameters(), lr=0.01)
        for _ in range(20):
            train_epoch(model, opt, data, lam=0.0, rate=1.0)
        models[kw["prior"]] = model
    plain, side = models["dithered"], models["side"]
    for (name, p), q in zip(plain.named_parameters(), side.parameters()):
        assert torch.equal(p, q), name
    assert torch.equal(side.conv1.codec.rate_prior.density, plain.conv1.codec.prior.density)
    assert side.conv1.codec.prior.updates == 20 and side.conv1.codec.prior.density.shape[0] == 4
    bits = measure_bits(side, data, side.conv1.channel)
    assert bits["prior_bits"] == 4 * measure_bits(plain, data, plain.conv1.channel)["prior_bits"]
    with pytest.raises(ValueError, match="model.rate_prior must be null or one of"):
        _gat_cfg(rate_prior="histogram")
