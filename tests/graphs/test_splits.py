"""dcomm/graphs/splits.py: random splits are disjoint, sized as asked and seeded; a graph's own masks
are checked; a random split seeded by null follows the run's seed."""

from __future__ import annotations

from types import SimpleNamespace

import pytest
import torch

from dcomm.data import DataError
from dcomm.graphs.config import SplitConfig
from dcomm.graphs.splits import apply_split, check_masks, random_split


def _labels(nodes: int = 1000, classes: int = 5, seed: int = 0) -> torch.Tensor:
    return torch.randint(classes, (nodes,), generator=torch.Generator().manual_seed(seed))


def _disjoint(*masks: torch.Tensor) -> bool:
    return bool((torch.stack(masks).sum(0) <= 1).all())


@pytest.mark.parametrize("test, val, n_test, n_val", [(0.2, 0.1, 200, 100), (300, 50, 300, 50), (0.25, 120, 250, 120)])
def test_a_random_split_is_disjoint_and_sized_as_asked(test, val, n_test, n_val):
    y = _labels()
    train, val_mask, test_mask = random_split(y, test, val, 20, seed=0)
    assert all(m.dtype == torch.bool and m.shape == y.shape for m in (train, val_mask, test_mask))
    assert _disjoint(train, val_mask, test_mask)
    assert (int(test_mask.sum()), int(val_mask.sum())) == (n_test, n_val)
    assert torch.bincount(y[train], minlength=5).tolist() == [20] * 5


def test_without_train_per_class_every_other_node_trains():
    y = _labels()
    train, val, test = random_split(y, 0.2, 0.2, None, seed=1)
    assert _disjoint(train, val, test) and bool((train | val | test).all())
    assert (int(train.sum()), int(val.sum()), int(test.sum())) == (600, 200, 200)


def test_the_seed_decides_the_split():
    y = _labels()
    a, b, c = (random_split(y, 0.2, 0.1, 20, seed=s) for s in (3, 3, 4))
    assert all(torch.equal(p, q) for p, q in zip(a, b))
    assert not any(torch.equal(p, q) for p, q in zip(a, c))
    state = torch.random.get_rng_state()
    random_split(y, 0.2, 0.1, 20, seed=3)
    assert torch.equal(torch.random.get_rng_state(), state)  # a generator of its own


def test_a_split_that_does_not_fit_the_graph_is_a_data_error():
    y = torch.tensor([0] * 50 + [1] * 5)
    with pytest.raises(DataError, match="train_per_class=10, but class 1 has only 5 nodes"):
        random_split(y, 0.2, 0.1, 10, seed=0)
    with pytest.raises(DataError, match=r"task.split.val \(30\) \+ task.split.test \(30\) exceed the 45 nodes"):
        random_split(y, 30, 30, 5, seed=0)
    with pytest.raises(DataError, match="leave none of the 55 nodes to train on"):
        random_split(y, 30, 25, None, seed=0)
    with pytest.raises(DataError, match="task.split.test=0.001 of 55 nodes is no node at all"):
        random_split(y, 0.001, 0.1, None, seed=0)


def _graph(nodes: int = 100, **masks):
    return SimpleNamespace(num_nodes=nodes, y=_labels(nodes, 3), **masks)


def test_a_graphs_own_masks_are_checked():
    n = 100
    own = {k: torch.zeros(n, dtype=torch.bool) for k in ("train_mask", "val_mask", "test_mask")}
    own["train_mask"][:10], own["val_mask"][10:30], own["test_mask"][30:] = True, True, True
    check_masks(_graph(**own), "g")
    with pytest.raises(DataError, match="g has no val_mask, test_mask: set task.split.kind=random"):
        check_masks(_graph(train_mask=own["train_mask"]), "g")
    with pytest.raises(DataError, match=r"g: val_mask must be a bool tensor of shape \(100,\), got torch.int64"):
        check_masks(_graph(**{**own, "val_mask": own["val_mask"].long()}), "g")
    with pytest.raises(DataError, match="g: train_mask and test_mask share 10 nodes"):
        check_masks(_graph(**{**own, "test_mask": own["test_mask"] | own["train_mask"]}), "g")
    with pytest.raises(DataError, match="g: test_mask selects no node"):
        check_masks(_graph(**{**own, "test_mask": torch.zeros(n, dtype=torch.bool)}), "g")


def test_apply_split_keeps_the_standard_masks_and_seeds_a_random_one_by_the_run_unless_told():
    n = 200
    standard = _graph(n, train_mask=torch.arange(n) < 50, val_mask=(torch.arange(n) >= 50) & (torch.arange(n) < 100),
                      test_mask=torch.arange(n) >= 100)
    kept = standard.train_mask.clone()
    assert torch.equal(apply_split(standard, SplitConfig(), 7, "g").train_mask, kept)
    runs = [apply_split(_graph(n), SplitConfig(kind="random", train_per_class=5), s, "g").train_mask for s in (1, 1, 2)]
    assert torch.equal(runs[0], runs[1]) and not torch.equal(runs[0], runs[2])
    fixed = [apply_split(_graph(n), SplitConfig(kind="random", train_per_class=5, seed=9), s, "g").train_mask
             for s in (1, 2)]
    assert torch.equal(fixed[0], fixed[1])
    assert torch.equal(fixed[0], random_split(_labels(n, 3), 0.2, 0.1, 5, seed=9)[0])
