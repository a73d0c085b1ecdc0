"""dcomm/graphs/config.py: the graph keys of ``task=cora`` are checked as they are composed, keys that
change nothing stay out of a run's identity (a default Cora run is what it was before they existed),
and a run's stored config reads back."""

from __future__ import annotations

import json
import subprocess
import sys
from dataclasses import asdict

import pytest

from dcomm.config import ConfigError, effective_config
from dcomm.graphs.config import SplitConfig, SyntheticConfig, edge_counts, pair_counts
from dcomm.runner import config_dicts
from dcomm.tasks.cora.config import CoraTaskConfig


def _task(objs) -> dict:
    return effective_config(config_dicts(objs))["task"]


def test_at_their_defaults_the_graph_keys_leave_a_cora_run_as_it_was(compose):
    objs = compose()
    assert _task(objs) == {"name": "cora", "dataset": "Cora"}
    assert objs["task"].graph == "Cora" and objs["task"].split == SplitConfig()
    assert _task(compose("task.synthetic.nodes=50", "task.split.test=0.5")) == {"name": "cora", "dataset": "Cora"}
    assert _task(compose("task.dataset=CiteSeer")) == {"name": "cora", "dataset": "CiteSeer"}


def test_the_keys_a_graph_source_reads_are_its_identity(compose):
    syn = _task(compose("task.dataset=synthetic", "task.split.kind=random", "task.synthetic.nodes=50"))
    assert set(syn) == {"name", "dataset", "synthetic", "split"} and syn["synthetic"]["nodes"] == 50
    assert syn["split"] == asdict(SplitConfig(kind="random"))
    user = compose("task.loader=pkg.graphs:load", "task.synthetic.nodes=50")
    assert _task(user) == {"name": "cora", "loader": "pkg.graphs:load"} and user["task"].graph == "pkg.graphs:load"
    drawn = _task(compose("task.loader=pkg.graphs:load", "task.split.kind=random", "task.split.test=100"))
    assert drawn["split"]["test"] == 100 and "dataset" not in drawn


@pytest.mark.parametrize("overrides, message", [
    (("task.dataset=synthetic",), "task.dataset=synthetic has no standard split: set task.split.kind=random"),
    (("task.loader=pkg.graphs:load", "task.dataset=CiteSeer"), "task.loader and task.dataset=CiteSeer both name the graph"),
    (("task.loader=pkg.graphs",), "task.loader must be null or 'package.module:function', got 'pkg.graphs'"),
    (("task.split.kind=stratified",), "task.split.kind must be one of standard, random; got 'stratified'"),
    (("task.split.test=1.0",), "task.split.test must be a share in (0, 1) or a count >= 1, got 1.0"),
    (("task.split.val=0",), "task.split.val must be a share in (0, 1) or a count >= 1, got 0"),
    (("task.split.test=0.6", "task.split.val=0.4"), "task.split.test + task.split.val must leave nodes to train on"),
    (("task.split.train_per_class=0",), "task.split.train_per_class must be null or an integer >= 1, got 0"),
    (("task.split.seed=-1",), "task.split.seed must be null or an integer >= 0, got -1"),
    (("task.synthetic.classes=1",), "task.synthetic.classes must be an integer in 2..1000, got 1"),
    (("task.synthetic.homophily=1.5",), "task.synthetic.homophily must lie in [0, 1], got 1.5"),
    (("task.synthetic.signal=-1",), "task.synthetic.signal must be a finite float >= 0, got -1"),
    (("task.synthetic.degree=0",), "task.synthetic.degree must be a finite float > 0, got 0"),
    (("task.synthetic.degree=0.001",), "task.synthetic.degree=0.001 gives 1000 nodes no edge"),
    (("task.synthetic.nodes=20", "task.synthetic.degree=15"), "task.synthetic asks for 120 edges within classes, "
                                                              "but 20 nodes in 4 classes have only 40 such pairs"),
])
def test_a_bad_graph_key_is_a_config_error_naming_it(compose, overrides, message):
    with pytest.raises(ConfigError) as info:
        compose(*overrides)
    assert str(info.value).startswith(message)


def test_a_runs_stored_config_reads_back_with_its_nested_keys():
    cfg = CoraTaskConfig(name="cora", dataset="synthetic", synthetic=SyntheticConfig(nodes=64),
                         split=SplitConfig(kind="random", test=10))
    stored = json.loads(json.dumps(asdict(cfg)))  # run_info.json holds plain dicts
    back = CoraTaskConfig(**stored)
    assert back == cfg and isinstance(back.synthetic, SyntheticConfig) and back.split.test == 10
    old = CoraTaskConfig(name="cora", dataset="Cora")  # a run recorded before these keys existed
    assert old.loader is None and old.split.kind == "standard"
    with pytest.raises(ValueError, match="task.split.kind must be one of"):
        CoraTaskConfig(name="cora", dataset="Cora", split={"kind": "nope"})


@pytest.mark.parametrize("nodes, classes", [(10, 2), (11, 3), (7, 7), (100, 6)])
def test_pair_counts_are_those_of_classes_dealt_evenly(nodes, classes):
    y = [i % classes for i in range(nodes)]
    within = sum(y[i] == y[j] for i in range(nodes) for j in range(i + 1, nodes))
    assert pair_counts(nodes, classes) == (within, nodes * (nodes - 1) // 2 - within)
    assert edge_counts(100, 4.0, 0.75) == (150, 50)


def test_the_graph_keys_import_no_torch(cli_env):
    code = "import sys, dcomm.graphs.config; print(sorted(m for m in ('torch', 'torch_geometric') if m in sys.modules))"
    proc = subprocess.run([sys.executable, "-c", code], env=cli_env, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "[]"
