"""Node splits: the graph's own masks checked, or a seeded random split by class."""

from __future__ import annotations

from typing import Optional, Union

import torch
from torch import Tensor

from dcomm.data import DataError

MASKS = ("train_mask", "val_mask", "test_mask")


def _size(key: str, value: Union[int, float], nodes: int) -> int:
    """A share of ``nodes`` (a float, rounded) or a count (an int)."""
    count = round(value * nodes) if isinstance(value, float) else int(value)
    if count < 1:
        raise DataError(f"{key}={value!r} of {nodes} nodes is no node at all")
    return count


def random_split(y: Tensor, test: Union[int, float], val: Union[int, float], train_per_class: Optional[int],
                 seed: int) -> tuple[Tensor, Tensor, Tensor]:
    """Disjoint train, validation and test masks, each ``[N]`` (bool), drawn with a generator of its own.

    One random order of the nodes decides everything: the first ``train_per_class`` nodes of each
    class (in that order) train; of the others, the first ``val`` validate and the next ``test`` test.
    With ``train_per_class=None`` the first ``val`` nodes validate, the next ``test`` test and every
    other node trains.

    Args:
        y (LongTensor): the class of each node, ``[N]``.
        test, val (int or float): a count of nodes, or a share of all :math:`N` nodes (rounded).
        train_per_class (int, optional): training nodes of each class.
        seed (int): seeds the order.

    Raises:
        DataError: when a class has fewer than ``train_per_class`` nodes, or too few nodes are left
            for validation and test.
    """
    nodes = y.numel()
    n_test, n_val = _size("task.split.test", test, nodes), _size("task.split.val", val, nodes)
    order = torch.randperm(nodes, generator=torch.Generator().manual_seed(seed))
    train = torch.zeros(nodes, dtype=torch.bool)
    if train_per_class is not None:
        classes = y[order]
        by_class = torch.argsort(classes, stable=True)  # positions in ``order``, class by class
        counts = torch.bincount(classes)
        rank = torch.arange(nodes) - (counts.cumsum(0) - counts).repeat_interleave(counts)
        short = torch.nonzero((counts > 0) & (counts < train_per_class)).flatten().tolist()
        if short:
            c = short[0]
            raise DataError(f"task.split.train_per_class={train_per_class}, but class {c} has only "
                            f"{int(counts[c])} nodes")
        train[order[by_class[rank < train_per_class]]] = True
    rest = order[~train[order]]
    if train_per_class is None:
        if n_val + n_test >= nodes:
            raise DataError(f"task.split.val ({n_val}) + task.split.test ({n_test}) leave none of the {nodes} "
                            f"nodes to train on")
    elif n_val + n_test > rest.numel():
        raise DataError(f"task.split.val ({n_val}) + task.split.test ({n_test}) exceed the {rest.numel()} nodes "
                        f"left after {int(train.sum())} training nodes")
    val_mask, test_mask = torch.zeros(nodes, dtype=torch.bool), torch.zeros(nodes, dtype=torch.bool)
    val_mask[rest[:n_val]] = True
    test_mask[rest[n_val:n_val + n_test]] = True
    if train_per_class is None:
        train[rest[n_val + n_test:]] = True
    return train, val_mask, test_mask


def check_masks(data, where: str) -> None:
    """Refuse ``data``'s masks (``MASKS``) unless each is a bool ``[N]`` tensor that selects a node, and
    no node is in two of them (``where`` names the graph in the message)."""
    nodes = data.num_nodes
    missing = [m for m in MASKS if getattr(data, m, None) is None]
    if missing:
        raise DataError(f"{where} has no {', '.join(missing)}: set task.split.kind=random for a random split")
    masks = [getattr(data, m) for m in MASKS]
    for name, mask in zip(MASKS, masks):
        if not isinstance(mask, Tensor) or mask.dtype != torch.bool or tuple(mask.shape) != (nodes,):
            shape = tuple(mask.shape) if isinstance(mask, Tensor) else type(mask).__name__
            raise DataError(f"{where}: {name} must be a bool tensor of shape ({nodes},), got "
                            f"{getattr(mask, 'dtype', '')} {shape}")
    for name, mask in zip(MASKS, masks):
        if not mask.any():
            raise DataError(f"{where}: {name} selects no node")
    for i in range(3):
        for j in range(i + 1, 3):
            both = int((masks[i] & masks[j]).sum())
            if both:
                raise DataError(f"{where}: {MASKS[i]} and {MASKS[j]} share {both} nodes")


def apply_split(data, split, seed: int, where: str):
    """``data`` with the split of ``split`` (a :class:`~dcomm.graphs.config.SplitConfig`): its own masks
    checked (``standard``) or a random split seeded by ``split.seed`` (None: ``seed``)."""
    if split.kind == "random":
        data.train_mask, data.val_mask, data.test_mask = random_split(
            data.y, split.test, split.val, split.train_per_class, seed if split.seed is None else split.seed)
    check_masks(data, where)
    return data


__all__ = ["MASKS", "apply_split", "check_masks", "random_split"]
