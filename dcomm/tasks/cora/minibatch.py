"""Mini-batch training of the graph task (``train.batch``): PyG's ``NeighborLoader`` over the
training nodes (:func:`dcomm.graphs.sampling.neighbor_loader`), an Adam step and an update of the
priors per batch.

An epoch is one pass over the training nodes, shuffled, in batches of ``train.batch`` seed nodes. A
batch's loss is the cross-entropy on its seed nodes (the first ``batch.batch_size`` of its subgraph),
plus the length penalty and the rate term of the messages on the subgraph's sampled edges, averaged
over their elements as :func:`~dcomm.tasks.cora.task.train_epoch` averages over every edge of the
graph; the priors are fitted to each batch's messages. Evaluation and model selection stay on the
full graph (:mod:`dcomm.tasks.cora.task`).

With every neighbour sampled (``fanout`` ``[-1, -1]``) the seeds' logits are those of the full graph
for the GAT and GraphSAGE; the GCN normalises by the degrees of the sampled subgraph, whose farthest
nodes lack their other edges, so it matches only where the subgraph is the whole graph.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Iterable, Iterator, Mapping, Sequence

import torch
import torch.nn.functional as F
from torch import Tensor
from torch_geometric.data import Data

from dcomm.gnn import ChannelGNN
from dcomm.losses import add_weighted
from dcomm.graphs.sampling import neighbor_loader

#: What a mini-batch run's ``train.csv`` adds to the graph task's fields (:class:`EpochStats`).
FIELDS = ("sampled_edges", "expected_bits_per_sampled_edge")


@dataclass
class EpochStats:
    """One mini-batch epoch, each figure the mean over its batches: the loss and its terms as
    :func:`~dcomm.tasks.cora.task.train_epoch` returns them, the real (non-self-loop) edges of a
    batch's subgraph, and ``expected`` bits per such edge, both layers summed (``docs/bits.md``)."""

    loss: float
    task_loss: float
    penalty: float
    rate: float
    batches: int
    sampled_edges: float
    expected_bits_per_sampled_edge: float

    def extra(self) -> dict[str, float]:
        """The :data:`FIELDS` of a ``train.csv`` row."""
        return {key: getattr(self, key) for key in FIELDS}


class MiniBatches:
    """The batches of a run: a ``NeighborLoader`` over ``data.train_mask`` and the generator that
    orders them and draws their neighbours (its state is :meth:`state_dict`).

    Args:
        data: the whole graph (``x`` ``(N, F)``, ``y`` ``(N,)``, ``edge_index`` ``(2, E)``, masks ``(N,)``).
        batch_size: seed (training) nodes per batch.
        fanout: in-neighbours sampled per node at each hop from the seeds (``-1``: all).
        seed: seeds the generator.
    """

    def __init__(self, data: Data, batch_size: int, fanout: Sequence[int], seed: int) -> None:
        self.generator = torch.Generator().manual_seed(int(seed))
        self.loader = neighbor_loader(data, data.train_mask, batch_size, fanout, self.generator)

    def __iter__(self) -> Iterator[Data]:
        return iter(self.loader)

    def __len__(self) -> int:
        return len(self.loader)

    def state_dict(self) -> dict[str, Any]:
        return {"generator": self.generator.get_state()}

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        self.generator.set_state(state["generator"])


def batch_objective(model: ChannelGNN, batch: Data, lam: float,
                    rate: float = 0.0) -> tuple[Tensor, float, float, float]:
    """The training loss of one batch (a forward in the model's mode): ``(loss, task loss, penalty,
    rate)``, the loss a differentiable scalar. As in :func:`~dcomm.tasks.cora.task.train_epoch`, a term
    whose weight is 0 is reported but kept out of the graph."""
    seeds = batch.batch_size
    logits = model(batch.x, batch.edge_index)[:seeds]
    loss = task_loss = F.cross_entropy(logits, batch.y[:seeds])
    loss, terms = add_weighted(loss, ((lam, model.penalty), (rate, model.rate)))
    return loss, task_loss.item(), terms[0], terms[1]


@torch.no_grad()
def sampled_edge_bits(model: ChannelGNN) -> tuple[int, float]:
    """The last forward's real edges and its ``expected`` bits per edge, summed over both layers (the
    exact expectation under the dither of what those edges' messages cost, from the sender outputs)."""
    msgs = model.messages()
    edges = msgs[0].links if msgs else 0
    if not edges:
        return 0, 0.0
    bits = sum(float(m.expected_bits.mean()) for m in msgs)
    return edges, bits


def train_minibatch_epoch(model: ChannelGNN, opt: torch.optim.Optimizer, batches: Iterable[Data], lam: float,
                          rate: float = 0.0) -> EpochStats:
    """One pass over ``batches``: per batch an Adam step on :func:`batch_objective`, then the priors'
    update from the batch's messages."""
    model.train()
    sums = [0.0] * 6
    count = 0
    for batch in batches:
        opt.zero_grad()
        loss, task_loss, penalty, rate_value = batch_objective(model, batch, lam, rate)
        loss.backward()
        opt.step()
        model.update_priors()
        edges, bits = sampled_edge_bits(model)
        for i, value in enumerate((loss.item(), task_loss, penalty, rate_value, edges, bits)):
            sums[i] += value
        count += 1
    loss_, task_, penalty_, rate_, edges_, bits_ = (s / max(count, 1) for s in sums)
    return EpochStats(loss_, task_, penalty_, rate_, count, edges_, bits_)


__all__ = ["FIELDS", "EpochStats", "MiniBatches", "batch_objective", "sampled_edge_bits", "train_minibatch_epoch"]
