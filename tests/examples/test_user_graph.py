"""examples/user_graph: a graph of one's own, named by ``task.loader``, trained through the ``dcomm``
command (its own split), measured in bits, evaluated again by ``dcomm-eval``; a bad path is one line."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
LOADER = "user_graph.graphs:load"
BITS = ("expected_bits_per_edge", "payload_bits_per_edge", "framed_bits_per_edge", "huffman_bits_per_edge",
        "entropy_bits_per_edge", "rate_bits_per_edge", "prior_bits")


@pytest.fixture
def examples_on_path(monkeypatch):
    """``examples/`` on ``sys.path``, as ``PYTHONPATH=examples`` puts it; the example unloaded afterwards."""
    monkeypatch.syspath_prepend(str(EXAMPLES))
    yield
    for name in [m for m in sys.modules if m == "user_graph" or m.startswith("user_graph.")]:
        del sys.modules[name]


def test_the_example_graph_trains_through_the_cli_and_evaluates_again(tmp_path, dcomm_main, examples_on_path):
    from user_graph.graphs import load

    graph = load()
    proc = dcomm_main(f"task.loader={LOADER}", "train.epochs=5", "train.threads=1", "logger=csv", "progress=false")
    assert proc.returncode == 0, proc.stderr[-3000:]
    run = tmp_path / "run"
    metrics = json.loads((run / "metrics.json").read_text())
    assert metrics["dataset"] == LOADER and metrics["epochs_run"] == 5
    assert metrics["config"]["task"] == {"name": "cora", "loader": LOADER}
    assert metrics["edges"] == graph.num_edges
    assert all(metrics[k] > 0 for k in BITS), {k: metrics.get(k) for k in BITS}
    assert metrics["framed_bits_per_edge"] > metrics["payload_bits_per_edge"]

    from dcomm.deploy.cli import eval_main

    assert eval_main([str(run), "--out", str(tmp_path / "eval.json")]) == 0  # the graph rebuilt by its loader
    again = json.loads((tmp_path / "eval.json").read_text())
    assert (again["test_acc"], again["val_acc"]) == (metrics["test_acc"], metrics["val_acc"])
    assert again["nodes"] == graph.num_nodes


@pytest.mark.parametrize("path, needles", [
    ("user_graph.graphs:nope", ("task.loader=user_graph.graphs:nope", "has no attribute 'nope'")),
    ("user_graph.graphs:CLASSES", ("user_graph.graphs.CLASSES is not callable",)),
    ("user_graphs.graphs:load", ("no module named 'user_graphs'", "PYTHONPATH")),
])
def test_a_bad_loader_is_one_line_before_anything_is_written(tmp_path, dcomm_main, assert_one_line_error,
                                                            assert_nothing_written, examples_on_path, path, needles):
    proc = dcomm_main(f"task.loader={path}", "train.epochs=1")
    assert proc.returncode == 2
    assert_one_line_error(proc, *needles)
    assert_nothing_written(tmp_path)
