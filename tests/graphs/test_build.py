"""dcomm/graphs/build.py: the graph of a task's config, Planetoid, synthetic or a loader's, with its
split; Cora's is the Planetoid loader's own, untouched."""

from __future__ import annotations

from types import SimpleNamespace

import pytest
import torch

from dcomm.data import DataError, load_planetoid
from dcomm.graphs.build import build_graph, prepare_graph
from dcomm.graphs.config import SplitConfig, SyntheticConfig
from dcomm.graphs.synthetic import homophilous_graph

TINY = SyntheticConfig(nodes=300, classes=3, degree=6.0, homophily=0.9, features=8, signal=2.0, seed=4)


def _source(**kw):
    return SimpleNamespace(**{"dataset": "Cora", "loader": None, "synthetic": SyntheticConfig(),
                              "split": SplitConfig(), **kw})


@pytest.fixture
def data_cfg(tmp_path, seed_dir):
    return SimpleNamespace(root=str(tmp_path / "data"), seed_dir=str(seed_dir), verify=True)


def test_cora_is_the_planetoid_graph_with_its_public_split(data_cfg):
    state = torch.random.get_rng_state()
    g = build_graph(_source(), data_cfg, seed=0)
    want = load_planetoid("Cora", data_cfg.root, data_cfg.seed_dir)[0]
    for key in ("x", "y", "edge_index", "train_mask", "val_mask", "test_mask"):
        assert torch.equal(g[key], want[key]), key
    assert int(g.train_mask.sum()) == 140 and torch.equal(torch.random.get_rng_state(), state)


def test_a_random_split_of_cora_replaces_its_masks(data_cfg):
    g = build_graph(_source(split=SplitConfig(kind="random", test=1000, val=500, train_per_class=10)), data_cfg, 0)
    assert [int(g[m].sum()) for m in ("train_mask", "val_mask", "test_mask")] == [70, 500, 1000]


def test_the_synthetic_graph_is_the_generators_with_a_split_seeded_by_the_run():
    split = SplitConfig(kind="random", train_per_class=10)
    a, b, c = (build_graph(_source(dataset="synthetic", synthetic=TINY, split=split), None, s) for s in (1, 1, 2))
    want = homophilous_graph(300, 3, 6.0, 0.9, 8, 2.0, seed=4)
    assert torch.equal(a.edge_index, want.edge_index) and torch.equal(a.x, want.x)
    assert torch.equal(a.train_mask, b.train_mask) and not torch.equal(a.train_mask, c.train_mask)
    assert torch.equal(a.edge_index, c.edge_index)  # the graph does not follow the run's seed


def test_a_loaders_graph_keeps_its_masks_or_takes_a_random_split(tmp_path, monkeypatch):
    (tmp_path / "tiny_graphs.py").write_text(
        "import torch\nfrom torch_geometric.data import Data\n"
        "def load():\n"
        "    n = 30\n"
        "    m = torch.arange(n)\n"
        "    return Data(x=torch.randn(n, 4), y=m % 2, edge_index=torch.stack([m, (m + 1) % n]),\n"
        "                train_mask=m < 10, val_mask=(m >= 10) & (m < 20), test_mask=m >= 20)\n"
        "def bare():\n"
        "    g = load()\n"
        "    del g.train_mask, g.val_mask, g.test_mask\n"
        "    return g\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    own = build_graph(_source(loader="tiny_graphs:load"), None, 0)
    assert int(own.train_mask.sum()) == 10 and int(own.test_mask.sum()) == 10
    drawn = build_graph(_source(loader="tiny_graphs:bare", split=SplitConfig(kind="random", test=5, val=5,
                                                                                train_per_class=3)), None, 0)
    assert [int(drawn[m].sum()) for m in ("train_mask", "val_mask", "test_mask")] == [6, 5, 5]
    with pytest.raises(DataError, match="task.loader=tiny_graphs:bare has no train_mask, val_mask, test_mask"):
        build_graph(_source(loader="tiny_graphs:bare"), None, 0)


def test_the_preflight_imports_a_loader_and_reads_no_file_for_a_synthetic_graph(tmp_path):
    with pytest.raises(DataError, match="no module named 'no_such_pkg_xyz'"):
        prepare_graph(_source(loader="no_such_pkg_xyz.graphs:load"), None, processed=False)
    root = tmp_path / "data"
    prepare_graph(_source(dataset="synthetic"), SimpleNamespace(root=str(root), seed_dir=None, verify=True), True)
    assert not root.exists()
