"""dcomm/graphs/loader.py: a user's loader by import path; every mistake in the path or in the graph it
returns is one DataError line that names the loader."""

from __future__ import annotations

import textwrap

import pytest
import torch
from torch_geometric.data import Data

from dcomm.data import DataError
from dcomm.graphs.loader import check_graph, load_user_graph, resolve_loader

MODULE = """
import torch
from torch_geometric.data import Data

def good():
    return Data(x=torch.randn(4, 3, dtype=torch.float64), y=torch.tensor([0, 1, 0, 1], dtype=torch.int32),
                edge_index=torch.tensor([[0, 1, 2], [1, 2, 3]], dtype=torch.int32))

def a_list():
    return [1, 2]

def needs(path):
    return None

class Graphs:
    @staticmethod
    def small():
        return good()

NOT_CALLABLE = 3
"""


@pytest.fixture
def user_module(tmp_path, monkeypatch):
    (tmp_path / "my_graphs.py").write_text(textwrap.dedent(MODULE))
    (tmp_path / "broken_graphs.py").write_text("import no_such_dependency_xyz\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    return "my_graphs"


def test_a_loader_returns_its_graph_with_floats_and_longs(user_module):
    g = load_user_graph(f"{user_module}:good")
    assert g.x.dtype == torch.float32 and g.y.dtype == torch.long and g.edge_index.dtype == torch.long
    assert g.edge_index.tolist() == [[0, 1, 2], [1, 2, 3]]
    assert load_user_graph(f"{user_module}:Graphs.small").num_nodes == 4  # a dotted attribute path


@pytest.mark.parametrize("path, message", [
    ("nope_pkg.graphs:load", "task.loader=nope_pkg.graphs:load: no module named 'nope_pkg' (is its folder on PYTHONPATH?)"),
    ("broken_graphs:load", "task.loader=broken_graphs:load: importing broken_graphs failed: No module named "
                           "'no_such_dependency_xyz'"),
    ("my_graphs:missing", "task.loader=my_graphs:missing: my_graphs has no attribute 'missing'"),
    ("my_graphs:NOT_CALLABLE", "task.loader=my_graphs:NOT_CALLABLE: my_graphs.NOT_CALLABLE is not callable (a int)"),
    ("my_graphs:needs", "task.loader=my_graphs:needs: my_graphs.needs must take no arguments"),
    ("my_graphs:a_list", "task.loader=my_graphs:a_list returned a list, expected a torch_geometric.data.Data"),
])
def test_a_bad_path_or_return_value_is_one_line(user_module, path, message):
    with pytest.raises(DataError) as info:
        load_user_graph(path)
    assert str(info.value).startswith(message) and "\n" not in str(info.value)


def test_resolve_loader_finds_the_callable_without_calling_it(user_module):
    import my_graphs

    assert resolve_loader(f"{user_module}:good") is my_graphs.good


def _data(**over):
    base = dict(x=torch.randn(3, 2), y=torch.tensor([0, 1, 1]), edge_index=torch.tensor([[0, 1], [1, 2]]))
    return Data(**{**base, **over})


@pytest.mark.parametrize("over, message", [
    ({"x": None}, "the graph's x must be a tensor, got NoneType"),
    ({"x": torch.ones(3, 2, dtype=torch.long)}, "x must be a float tensor [nodes, features], got torch.int64 (3, 2)"),
    ({"y": torch.tensor([0.0, 1.0, 1.0])}, "y must be an integer tensor of shape (3,)"),
    ({"y": torch.tensor([0, 1])}, "y must be an integer tensor of shape (3,)"),
    ({"y": torch.tensor([0, -1, 1])}, "y must hold classes 0, 1, ..., got -1"),
    ({"edge_index": torch.tensor([[0, 1, 2]])}, "edge_index must be an integer tensor [2, edges], got torch.int64 (1, 3)"),
    ({"edge_index": torch.tensor([[0, 1], [1, 3]])}, "edge_index holds node ids outside 0..2"),
    ({"edge_index": torch.tensor([[0, 1], [0, 1]])}, "the graph has no edges between two nodes"),
    ({"edge_index": torch.zeros(2, 0, dtype=torch.long)}, "the graph has no edges between two nodes"),
])
def test_a_graph_without_x_y_or_edges_is_refused(over, message):
    with pytest.raises(DataError) as info:
        check_graph(_data(**over), "where")
    assert str(info.value).startswith(f"where: {message}")
