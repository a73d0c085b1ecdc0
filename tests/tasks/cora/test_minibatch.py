"""Mini-batch training of the graph task (``train.batch``, :mod:`dcomm.tasks.cora.minibatch`) and its
sampler (:mod:`dcomm.graphs.sampling`): what is sampled, a full-neighbourhood batch of every training
node equals a full-batch step, determinism, resume, config errors, run identity; (slow) it learns."""

from __future__ import annotations

import copy
import csv

import pytest
import torch

from dcomm.checkpoint import CHECKPOINT, load_checkpoint
from dcomm.config import ConfigError, effective_config
from dcomm.graphs.sampling import neighbor_loader
from dcomm.graphs.synthetic import homophilous_graph
from dcomm.runner import run
from dcomm.runs import identity
from dcomm.tasks.cora import CoraTask, train_epoch
from dcomm.tasks.cora import minibatch
from dcomm.tasks.cora.minibatch import MiniBatches, train_minibatch_epoch

# a tiny synthetic graph with a random split: every run below takes a second or two
SYN = ("task.dataset=synthetic", "task.split.kind=random", "task.synthetic.nodes=240", "task.synthetic.features=16",
       "task.synthetic.degree=6", "task.split.train_per_class=null", "train.threads=1",
       "train.log_every=0", "logger=csv", "train.patience=0")
MB = ("train.batch=48", "train.fanout=[4,3]")


@pytest.fixture
def objs(compose):
    return lambda *overrides: compose(*SYN, *overrides)


def _rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


# -- the sampler ----------------------------------------------------------------------------------
def test_the_sampler_draws_up_to_fanout_distinct_in_neighbours_of_real_edges():
    g = homophilous_graph(400, 4, 8.0, 0.8, 4, 1.0, 0)
    indeg = torch.bincount(g.edge_index[1], minlength=g.num_nodes)
    seeds = torch.arange(0, 400, 3)
    loader = neighbor_loader(g, seeds, 32, [5, 3], torch.Generator().manual_seed(0))
    seen = []
    for b in loader:
        assert torch.equal(b.x, g.x[b.n_id]) and torch.equal(b.y, g.y[b.n_id])
        # every sampled edge is an edge of the graph, once; the first batch_size nodes are the seeds
        assert torch.equal(g.edge_index[:, b.e_id], b.n_id[b.edge_index])
        assert b.e_id.unique().numel() == b.e_id.numel() and b.n_id.unique().numel() == b.n_id.numel()
        got = torch.bincount(b.edge_index[1], minlength=b.num_nodes)
        first, second = b.num_sampled_nodes[0], b.num_sampled_nodes[1]
        assert first == b.batch_size
        assert torch.equal(got[:first], indeg[b.n_id[:first]].clamp(max=5))  # hop 0: up to 5 per seed
        assert torch.equal(got[first:first + second], indeg[b.n_id[first:first + second]].clamp(max=3))
        assert not got[first + second:].any()  # the last hop's nodes only send
        seen.append(b.n_id[:b.batch_size])
    assert torch.equal(torch.cat(seen).sort().values, seeds)  # an epoch is one pass over the seeds


def test_full_fanout_takes_the_two_hop_in_neighbourhood_whatever_the_seed():
    g = homophilous_graph(300, 3, 4.0, 0.8, 4, 1.0, 1)
    a, b = (next(iter(neighbor_loader(g, torch.tensor([7, 50]), 2, [-1, -1], torch.Generator().manual_seed(s),
                                      shuffle=False))) for s in (5, 6))
    src, dst = g.edge_index
    hop1 = src[(dst == 7) | (dst == 50)].unique()
    near = torch.cat([torch.tensor([7, 50]), hop1]).unique()
    want = torch.isin(dst, near)  # every in-edge of the seeds and of their neighbours
    assert sorted(a.e_id.tolist()) == want.nonzero().view(-1).tolist()
    assert torch.equal(a.e_id, b.e_id) and torch.equal(a.n_id, b.n_id)  # nothing was drawn


# -- a full-neighbourhood batch of all training nodes is a full-batch step ------------------------------
def _grads(model):
    return {n: p.grad.clone() for n, p in model.named_parameters() if p.grad is not None}


@pytest.mark.parametrize("model, everyone", [("gat", False), ("sage", False), ("gcn", True), ("gat", True)])
def test_one_batch_of_every_neighbour_equals_a_full_batch_step(objs, model, everyone):
    """channel=real, no dropout: the same loss and gradients to float rounding (the sums run in another
    order). GAT and GraphSAGE are exact at the seeds for any training set; GCN normalises by the sampled
    subgraph's degrees, so only a batch of every node (the whole graph) matches it."""
    task = CoraTask.from_config(objs(f"model={model}", "channel=real", "model.dropout=0"), 0)
    data = task.data
    if everyone:
        data.train_mask = torch.ones_like(data.train_mask)
    full, mini = copy.deepcopy(task.model), copy.deepcopy(task.model)
    loss, task_loss, *_ = train_epoch(full, torch.optim.SGD(full.parameters(), lr=0.0), data, 0.0)
    batches = MiniBatches(data, int(data.train_mask.sum()), [-1, -1], seed=0)
    stats = train_minibatch_epoch(mini, torch.optim.SGD(mini.parameters(), lr=0.0), batches, 0.0)
    assert stats.batches == 1
    assert stats.loss == pytest.approx(loss, rel=1e-6) and stats.task_loss == pytest.approx(task_loss, rel=1e-6)
    a, b = _grads(full), _grads(mini)
    assert a.keys() == b.keys() and a
    for name in a:
        torch.testing.assert_close(b[name], a[name], rtol=1e-5, atol=1e-7, msg=name)
    real_edges = int((data.edge_index[0] != data.edge_index[1]).sum())
    assert stats.sampled_edges <= real_edges and (stats.sampled_edges == real_edges) == everyone
    assert stats.expected_bits_per_sampled_edge == 32 * sum(m.elements for m in mini.messages())


# -- runs -------------------------------------------------------------------------------------------
def test_the_same_seed_gives_the_same_mini_batch_run_and_another_batch_seed_another(tmp_path, objs):
    a = run(objs(*MB, "train.epochs=3"), tmp_path / "a", seed=0)
    b = run(objs(*MB, "train.epochs=3"), tmp_path / "b", seed=0)
    run(objs(*MB, "train.epochs=3", "train.batch_seed=7"), tmp_path / "c", seed=0)
    text = {k: (tmp_path / k / "train.csv").read_text() for k in "abc"}
    assert text["a"] == text["b"] and text["a"] != text["c"]
    drop = ("train_seconds", "config")
    assert {k: v for k, v in a.items() if k not in drop} == {k: v for k, v in b.items() if k not in drop}
    rows = _rows(tmp_path / "a" / "train.csv")
    assert set(minibatch.FIELDS) <= set(rows[0]) and len(rows) == 3
    assert all(0 < float(r["sampled_edges"]) and 0 < float(r["expected_bits_per_sampled_edge"]) for r in rows)
    # the final figures are the full graph's, under the names of a full-batch run
    assert a["edges"] == 240 * 6 and "expected_bits_per_sampled_edge" not in a


def test_a_mini_batch_run_resumes_at_an_epoch_boundary_to_the_uninterrupted_result(tmp_path, objs, monkeypatch,
                                                                                     interrupt):
    o = objs(*MB, "train.epochs=6", "train.checkpoint_every=2")
    whole = run(o, tmp_path / "whole", seed=1)
    interrupt(minibatch, "train_minibatch_epoch", at_call=4)  # in epoch 4: the last checkpoint is epoch 2's
    with pytest.raises(KeyboardInterrupt):
        run(o, tmp_path / "cut", seed=1)
    state = load_checkpoint(tmp_path / "cut" / CHECKPOINT, "cora")
    assert state["task"]["epoch"] == 2 and "generator" in state["task"]["batches"]
    monkeypatch.undo()
    resumed = run(o, tmp_path / "cut", seed=1, resume=True)
    assert (tmp_path / "cut" / "train.csv").read_text() == (tmp_path / "whole" / "train.csv").read_text()
    assert {k: v for k, v in resumed.items() if k != "train_seconds"} == \
        {k: v for k, v in whole.items() if k != "train_seconds"}


# -- config -------------------------------------------------------------------------------------------
@pytest.mark.parametrize("override, message", [
    ("train.batch=0", "train.batch must be null or an integer >= 1, got 0"),
    ("train.fanout=[10]", "train.fanout must be a list of 2 integers, each >= 1 or -1, got [10]"),
    ("train.fanout=[10,0]", "train.fanout must be a list of 2 integers, each >= 1 or -1, got [10, 0]"),
    ("train.fanout=[10,-2]", "train.fanout must be a list of 2 integers, each >= 1 or -1, got [10, -2]"),
    ("train.batch_seed=-1", "train.batch_seed must be null or an integer >= 0, got -1"),
])
def test_a_bad_mini_batch_value_is_a_one_line_config_error(compose, override, message):
    with pytest.raises(ConfigError) as err:
        compose(override)
    assert message in str(err.value) and "\n" not in str(err.value)


def test_a_teacher_needs_full_batch(compose):
    with pytest.raises(ConfigError, match=r"train.batch must be null with a teacher"):
        compose("teacher=real", "train.batch=64")
    compose("teacher=real", "teacher.weight=0", "train.batch=64")  # a teacher of weight 0 is none


def test_the_mini_batch_keys_at_their_defaults_leave_the_run_identity_as_before(compose_cfg):
    from omegaconf import OmegaConf

    plain = OmegaConf.to_container(compose_cfg("task=cora"), resolve=True)
    assert {"batch", "fanout", "batch_seed"}.isdisjoint(effective_config(plain)["train"])
    before = copy.deepcopy(plain)
    for key in ("batch", "fanout", "batch_seed"):
        before["train"].pop(key)
    assert identity(plain) == identity(before) and effective_config(plain) == effective_config(before)
    mini = effective_config(OmegaConf.to_container(compose_cfg("train.batch=256"), resolve=True))["train"]
    assert (mini["batch"], mini["fanout"], mini["batch_seed"]) == (256, [10, 10], None)


# -- (slow) it learns ---------------------------------------------------------------------------------
@pytest.mark.slow
def test_a_gat_trained_in_mini_batches_learns_a_synthetic_graph(tmp_path, compose):
    """3000 nodes in 4 classes, 2100 training nodes in batches of 256 with fanout [10, 10], discrete M=16."""
    o = compose("task.dataset=synthetic", "task.split.kind=random", "task.synthetic.nodes=3000",
                "task.split.train_per_class=null", "train.batch=256", "train.epochs=10", "train.threads=1",
                "train.log_every=0", "logger=csv")
    m = run(o, tmp_path / "r", seed=0)
    assert m["test_acc"] > 0.7 and m["val_acc"] > 0.7  # chance: 0.25
