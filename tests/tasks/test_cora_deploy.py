"""Cora split into partitions (``dcomm.tasks.cora.deploy``): the predictions of every split, in one process
or one process per partition over ZeroMQ, are those of the whole graph; cut-link frames are counted."""

from __future__ import annotations

import json
import multiprocessing
import os

import pytest

from dcomm.deploy.cli import deploy_main, eval_main
from dcomm.deploy.partitions import owners
from dcomm.tasks.cora.deploy import deploy_graph, evaluate_graph
from dcomm.deploy.base import load_run
from dcomm.link.frames import OVERHEAD_BYTES

from deploy_runs import trained_cora  # noqa: F401  (the module-scoped short Cora runs)

SLOW = pytest.mark.slow  # `make test-slow`: the other channels, each its own short training run
RUNS = [("channel=discrete", "channel.levels=4"),
        pytest.param(("channel=discrete", "model.dither=node"), marks=SLOW),
        pytest.param(("channel=real",), marks=SLOW), pytest.param(("channel=gumbel", "channel.levels=4"), marks=SLOW),
        ("model=gcn", "channel=discrete", "channel.levels=4"), ("model=sage", "channel=discrete", "channel.levels=4"),
        pytest.param(("model=sage", "channel=real"), marks=SLOW)]


def test_owners_are_contiguous_blocks_or_metis_parts():
    import torch

    assert owners(10, 3).tolist() == [0, 0, 0, 0, 1, 1, 1, 2, 2, 2]
    ring = torch.tensor([[i for i in range(12)], [(i + 1) % 12 for i in range(12)]])  # a 12-cycle
    parts = owners(12, 3, ring, "metis")
    assert sorted(parts.bincount().tolist()) == [4, 4, 4]
    assert int((parts[ring[0]] != parts[ring[1]]).sum()) == 3  # three arcs of 4: the fewest cuts
    with pytest.raises(ValueError, match="partitioner must be one of metis, blocks"):
        owners(10, 2, ring, "random")


@pytest.mark.parametrize("overrides", RUNS, ids=["discrete-4", "discrete-node", "real", "gumbel-4", "gcn-discrete-4",
                                                 "sage-discrete-4", "sage-real"])
def test_every_split_predicts_what_the_whole_graph_predicts(trained_cora, overrides):  # noqa: F811
    path = trained_cora(*overrides)
    run, metrics = load_run(path), json.loads((path / "metrics.json").read_text())
    one = evaluate_graph(run, partitions=1)
    assert (one["test_acc"], one["val_acc"]) == (metrics["test_acc"], metrics["val_acc"])  # the run's own evaluation
    assert one["cut_links"] == one["frame_bits"] == 0
    cut = {}
    for parts, partitioner in ((2, "blocks"), (4, "metis")):
        split = evaluate_graph(run, partitions=parts, partitioner=partitioner)
        assert split["predictions_sha256"] == one["predictions_sha256"]
        assert split["frames"] == 2 * split["cut_links"]  # one frame per cut link and layer
        assert split["frame_bits"] == 8 * (split["frame_bytes"] - OVERHEAD_BYTES * split["frames"])
        cut[parts, partitioner] = split["cut_links"]
    assert 0 < cut[4, "metis"] < cut[2, "blocks"] < one["links"]  # METIS cuts far fewer, even into more parts


@pytest.mark.slow
def test_partitions_in_processes_equal_partitions_in_one(trained_cora):  # noqa: F811
    run = load_run(trained_cora("channel=discrete", "channel.levels=4"))
    one, many = evaluate_graph(run, partitions=2, partitioner="metis"), deploy_graph(run, partitions=2,
                                                                                    partitioner="metis")
    assert multiprocessing.active_children() == []
    for key in ("predictions_sha256", "test_acc", "cut_links", "frames", "frame_bytes", "frame_bits"):
        assert many[key] == one[key], key
    assert len(set(many["processes"])) == 2 and os.getpid() not in many["processes"]
    assert many["socket_bytes"] == many["frame_bytes"] + 6 * (many["parts"] - many["frames"])  # + link headers


def test_cora_options_are_one_line_errors(trained_cora, tmp_path, capsys):  # noqa: F811
    """Options a graph run cannot use are refused in one line, as a new user would try them."""
    path = str(trained_cora("channel=discrete", "channel.levels=4"))
    for argv, message in ((["--flip", "0.1"], "faults on a Cora run apply to every link in one process"),
                          (["--partitions", "3000"], "--partitions must be in 1..2708, got 3000"),
                          (["--greedy", "--episodes", "5"], "--episodes does not apply to a task=cora run (it takes: "
                                                           "--flip, --flip-01, --flip-10, --erase, --partitions"),
                          (["--erase", "0.1", "--hold"], "--hold does not apply to a task=cora run")):
        assert deploy_main([path, "--out", str(tmp_path / "o.json"), *argv]) == 2
        err = capsys.readouterr().err.strip()
        assert message in err and "\n" not in err
    with pytest.raises(SystemExit):
        deploy_main([path, "--out", str(tmp_path / "o.json"), "--partitions", "0"])
    assert "argument --partitions: must be >= 1, got 0" in capsys.readouterr().err
    from dcomm.deploy.robustness import main as robustness_main

    assert robustness_main([path, "--hold"]) == 2  # the same rule as dcomm-deploy's options
    assert "--hold does not apply to a task=cora run (it takes: --flip," in capsys.readouterr().err
    assert eval_main([path, "--out", str(tmp_path / "e.json"), "--partitions", "4"]) == 0
    assert json.loads((tmp_path / "e.json").read_text())["partitions"] == 4


@pytest.mark.parametrize("model", ["gat", "gcn", "sage"])
def test_faults_on_every_link_are_seeded_and_a_perfect_link_is_the_run_itself(trained_cora, model):  # noqa: F811
    from dcomm.tasks.cora.deploy import evaluate_faults
    from dcomm.link.faults import FaultConfig

    path = trained_cora(*(() if model == "gat" else (f"model={model}",)), "channel=discrete", "channel.levels=4")
    run, metrics = load_run(path), json.loads((path / "metrics.json").read_text())
    perfect = evaluate_faults(run, faults=FaultConfig(), seed=0)
    assert perfect["test_acc"] == metrics["test_acc"] and perfect["erased"] == 0
    half = [evaluate_faults(run, faults=FaultConfig(erase=0.5), seed=s) for s in (0, 0, 1)]
    assert half[0]["predictions_sha256"] == half[1]["predictions_sha256"] != half[2]["predictions_sha256"]
    assert 0.45 < half[0]["erased"] / half[0]["received"] < 0.55
    everything = evaluate_faults(run, faults=FaultConfig(flip=0.5), seed=0)
    assert everything["erased"] == everything["received"]  # no frame of a few bytes survives p = 0.5


def test_a_synthetic_graph_with_a_split_drawn_by_the_run_seed_deploys_as_it_trained(trained_cora):  # noqa: F811
    """The deploy rebuilds the graph and the split from the run's config and seed (dcomm.graphs.build)."""
    path = trained_cora("task.dataset=synthetic", "task.split.kind=random", "task.split.train_per_class=10",
                        "task.synthetic.nodes=300", "task.synthetic.classes=3", "task.synthetic.features=16")
    run, metrics = load_run(path), json.loads((path / "metrics.json").read_text())
    assert metrics["seed"] == 1 and metrics["dataset"] == "synthetic" and run.data.num_nodes == 300
    one = evaluate_graph(run, partitions=1)
    assert (one["test_acc"], one["val_acc"]) == (metrics["test_acc"], metrics["val_acc"])
    split = evaluate_graph(run, partitions=3, partitioner="metis")
    assert split["predictions_sha256"] == one["predictions_sha256"] and split["cut_links"] > 0
