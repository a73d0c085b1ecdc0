"""The graph task: full-batch (or mini-batch: :mod:`dcomm.tasks.cora.minibatch`) training of a GNN with channels,
model selection by validation accuracy, bits measured on the wire."""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import Any, Callable, Mapping, Optional

import torch
import torch.nn.functional as F

from dcomm.channels import Channel, build_channel
from dcomm.bits.ans import information_bits
from dcomm.gnn import ChannelGNN
from dcomm.losses import add_weighted
from dcomm.graphs.build import build_graph
from dcomm.bits.huffman import MessageCodebook
from dcomm.registry import TASKS
from dcomm.tasks.base import Objects, Task
from dcomm.tasks.cora.config import CoraTaskConfig
from dcomm.tasks.cora.distill import Distillation, teacher_probs
from dcomm.tasks.cora import minibatch

EVAL_SEED = 12345  # evaluations replay one draw of the channel's randomness, so epochs are comparable
#: the task of ``train.partitions`` (partition-parallel training), by path: it builds on this module
PARTITIONED = "dcomm.tasks.cora.partitioned:PartitionedCoraTask"


@dataclass
class EvalResult:
    loss: float
    val_acc: float
    test_acc: float
    train_acc: float


class EarlyStopping:
    """GAT-paper rule: stop when neither val accuracy nor val loss improved for ``patience`` epochs."""

    def __init__(self, patience: int) -> None:
        self.patience, self.wait = patience, 0
        self.best_acc, self.best_loss = -1.0, float("inf")

    def stop(self, ev: EvalResult) -> bool:
        if ev.val_acc > self.best_acc or ev.loss < self.best_loss:
            self.best_acc, self.best_loss = max(self.best_acc, ev.val_acc), min(self.best_loss, ev.loss)
            self.wait = 0
        else:
            self.wait += 1
        return bool(self.patience) and self.wait >= self.patience


def _accuracy(logits: torch.Tensor, y: torch.Tensor, mask: torch.Tensor) -> float:
    return float((logits[mask].argmax(-1) == y[mask]).float().mean())


@torch.no_grad()
def eval_logits(model: ChannelGNN, data, channel: Channel) -> torch.Tensor:
    """Eval-mode logits ``(N, classes)`` under the channel's fixed replay draw."""
    model.eval()
    with channel.replay(EVAL_SEED):
        return model(data.x, data.edge_index)


@torch.no_grad()
def evaluate(model: ChannelGNN, data, channel: Channel) -> EvalResult:
    """Eval-mode forward under the channel's fixed replay draw (the global RNG is left untouched)."""
    logits = eval_logits(model, data, channel)
    loss = float(F.cross_entropy(logits[data.val_mask], data.y[data.val_mask]))
    return EvalResult(
        loss, *(_accuracy(logits, data.y, m) for m in (data.val_mask, data.test_mask, data.train_mask))
    )


def _forward_messages(model: ChannelGNN, data) -> list:
    model(data.x, data.edge_index)
    return model.messages()


@torch.no_grad()
def measure_bits(model: ChannelGNN, data, channel: Channel,
                 messages: Optional[Callable[[], list]] = None) -> dict[str, float]:
    """Bits per edge, summed over both layers, in the vocabulary of ``docs/bits.md`` (every stream is
    decoded and checked; no code or prior is fitted on the messages it counts):

    * ``expected_bits_per_edge`` (exact expectation) and ``payload_bits_per_edge`` (counted): the
      thesis's code, which is not uniquely decodable;
    * ``framed_bits_per_edge``: the channel's own framed stream of each layer, header included
      (:meth:`Channel.wire_bits`);
    * ``huffman_bits_per_edge``: each layer's messages as whole words of a Huffman code
      (:class:`~dcomm.bits.huffman.MessageCodebook`) fitted on the other half of the edges, under
      another draw of the channel's noise (two folds of a seeded split of the edges);
    * ``entropy_bits_per_edge``: each layer's messages as one stream of the channel's entropy coder,
      header included, under the model's prior as training left it; beside it ``rate_bits_per_edge``
      (that prior's information content of the same symbols) and ``prior_bits`` (what sending the
      priors once would cost, counted apart from the edges).

    Channels without symbols report the first three only. ``messages`` runs the eval-mode forward and
    returns each layer's :class:`~dcomm.gnn.links.EdgeMessages` (default: ``model`` on the whole
    ``data`` in this process; :mod:`dcomm.tasks.cora.partitioned` assembles them from its ranks).
    """
    model.eval()
    forward = messages or (lambda: _forward_messages(model, data))
    with channel.replay(EVAL_SEED + 1):  # a draw to fit the Huffman codebook on
        fit = [m.sent for m in forward()]
    with channel.replay(EVAL_SEED):
        msgs = forward()
    return count_bits(msgs, fit, channel)


def count_bits(msgs: list, fit: list[torch.Tensor], channel: Channel) -> dict[str, float]:
    """:func:`measure_bits` of the layers' messages ``msgs`` (``fit``: the symbols of another draw, for the
    Huffman codebooks)."""
    edges = msgs[0].payload_bits.numel()
    out: dict[str, float] = {
        "edges": edges,
        "elements_per_edge": sum(m.elements for m in msgs),
        "expected_bits_per_edge": sum(float(m.expected_bits.mean()) for m in msgs),
        "payload_bits_per_edge": sum(float(m.payload_bits.mean()) for m in msgs),
        "framed_bits_per_edge": sum(channel.wire_bits(m.sent) for m in msgs) / edges,
    }
    levels = channel.alphabet_size
    if levels is None or not edges:
        return out
    fold = torch.randperm(edges, generator=torch.Generator().manual_seed(EVAL_SEED)) % 2 == 0
    out["huffman_bits_per_edge"] = sum(
        MessageCodebook.fit(f.reshape(edges, -1)[~part], levels).coded_bits(m.sent.reshape(edges, -1)[part])
        for m, f in zip(msgs, fit) for part in (fold, ~fold)) / edges
    if all(m.prior is not None for m in msgs):
        tables = [m.prior_table() for m in msgs]
        out["entropy_bits_per_edge"] = sum(channel.coded_bits(m.sent, t) for m, t in zip(msgs, tables)) / edges
        out["rate_bits_per_edge"] = sum(information_bits(m.sent, t) for m, t in zip(msgs, tables)) / edges
        out["prior_bits"] = sum(m.prior.parameter_bits for m in msgs)
    return out


def train_epoch(model: ChannelGNN, opt: torch.optim.Optimizer, data, lam: float,
                rate: float = 0.0, distill: Optional[Distillation] = None) -> tuple[float, ...]:
    """One full-batch Adam step, then the priors' update; returns (loss, task loss, penalty, rate), and
    the distillation term last when there is one.

    A term whose weight is 0 is logged but kept out of the graph."""
    model.train()
    opt.zero_grad()
    logits = model(data.x, data.edge_index)
    loss = task_loss = F.cross_entropy(logits[data.train_mask], data.y[data.train_mask])
    extra = []
    if distill is not None:
        term = distill(logits)
        loss = loss + distill.weight * term
        extra.append(term.item())
    loss, terms = add_weighted(loss, ((lam, model.penalty), (rate, model.rate)))
    loss.backward()
    opt.step()
    model.update_priors()
    return (loss.item(), task_loss.item(), terms[0], terms[1], *extra)


def train_selected(objs: Objects, seed: int) -> dict[str, Any]:
    """Train the run of ``objs`` at ``seed`` in this process, as the runner would (a teacher,
    :mod:`dcomm.tasks.cora.distill`): its selected model's eval-mode logits ``(N, classes)`` and scores.
    The global random state is left as it was."""
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        task = CoraTask.from_config(objs, seed)
        while not task.finished:
            task.train_iteration()
        best = task.best
        task.model.load_state_dict(best["state"])
        logits = eval_logits(task.model, task.data, task.channel)
    return {"logits": logits, "val_acc": best["val_acc"], "test_acc": best["test_acc"], "best_epoch": best["epoch"],
            "epochs_run": task.epoch}


@TASKS.register("cora", CoraTaskConfig)
class CoraTask(Task):
    """Node classification on a graph (:mod:`dcomm.graphs`) by a :class:`~dcomm.gnn.ChannelGNN` (``model=gat|gcn|sage``).

    One iteration is one epoch: a training step (or, with ``train.batch``, a pass over the training
    nodes in sampled mini-batches, :mod:`dcomm.tasks.cora.minibatch`), then an evaluation on the whole
    graph. The selected model is the one
    of best validation accuracy among epochs trained at the full penalty weight (after
    ``loss.delay + loss.ramp``); early stopping (``train.patience``) counts only those epochs too.
    """

    execution = "dcomm.tasks.cora.deploy"
    report = "dcomm.tasks.cora.report"
    smoke = ("train.epochs=6",)

    fields = ["epoch", "loss", "task_loss", "penalty", "rate", "train_acc", "val_loss", "val_acc", "test_acc"]
    step_key = "epoch"
    unit = "epoch"
    summary_keys = ("val_acc", "test_acc", "expected_bits_per_edge", "payload_bits_per_edge", "framed_bits_per_edge",
                    "entropy_bits_per_edge")

    def __init__(self, objs: Objects, data, channel: Channel, model: ChannelGNN, opt: torch.optim.Optimizer,
                 distill: Optional[Distillation] = None, batches: Optional[minibatch.MiniBatches] = None) -> None:
        self.cfg, self.loss_cfg, self.train_cfg = objs["task"], objs["loss"], objs["train"]
        self.data, self.channel, self.model, self.opt = data, channel, model, opt
        self.distill, self.batches = distill, batches
        if distill is not None:
            self.fields = [*type(self).fields, "distill"]
        if batches is not None:
            self.fields = [*type(self).fields, *minibatch.FIELDS]
        self.epoch = 0
        self.best: dict[str, Any] = {"val_acc": -1.0, "epoch": 0}
        self.stopper = EarlyStopping(self.train_cfg.patience)
        self.stopped = False

    @classmethod
    def from_config(cls, objs: Objects, seed: int) -> "CoraTask":
        if getattr(objs["train"], "partitions", None) is not None:  # P ranks, this process rank 0
            module, name = PARTITIONED.split(":")
            return getattr(importlib.import_module(module), name).from_config(objs, seed)
        data = build_graph(objs["task"], objs["data"], seed)
        teacher = objs.get("teacher")
        distill = None
        if teacher is not None and teacher.weight:
            distill = Distillation(teacher_probs(objs, seed, train_selected), teacher.weight, teacher.temperature)
        channel = build_channel(objs["channel"])
        model = objs["model"].build(data.num_features, int(data.y.max()) + 1, channel, objs.get("faults"))
        train = objs["train"]
        opt = torch.optim.Adam(model.parameters(), lr=train.lr, weight_decay=train.weight_decay)
        batches = None
        if getattr(train, "batch", None) is not None:
            batch_seed = seed if train.batch_seed is None else train.batch_seed
            batches = minibatch.MiniBatches(data, train.batch, train.fanout, batch_seed)
        return cls(objs, data, channel, model, opt, distill, batches)

    @property
    def iteration(self) -> int:
        return self.epoch

    @property
    def position(self) -> int:
        return self.epoch

    @property
    def total(self) -> int:
        return self.train_cfg.epochs

    @property
    def finished(self) -> bool:
        return self.stopped or self.epoch >= self.train_cfg.epochs

    def describe(self) -> str:
        return f"cora {self.channel.label()}"

    def train_iteration(self) -> dict[str, Any]:
        self.epoch += 1
        epoch, progress = self.epoch, self.epoch - 1
        extra: dict[str, Any] = {}
        if self.batches is not None:
            stats = minibatch.train_minibatch_epoch(self.model, self.opt, self.batches, self.loss_cfg.weight(progress),
                                                    self.loss_cfg.rate_weight(progress))
            loss, task_loss, penalty, rate, distill = stats.loss, stats.task_loss, stats.penalty, stats.rate, []
            extra = stats.extra()
        else:
            loss, task_loss, penalty, rate, *distill = self._train_step(progress)
        ev = self._evaluate()
        # Model selection and early stopping count only epochs trained at the full lambda
        # (after loss.delay + loss.ramp), so a delayed penalty cannot select an unpenalized model.
        full = self.loss_cfg.full(progress)
        if full and ev.val_acc > self.best["val_acc"]:
            self.best = {"epoch": epoch, "val_acc": ev.val_acc, "test_acc": ev.test_acc,
                         "state": {k: v.clone() for k, v in self.model.state_dict().items()}}
        if full and self.stopper.stop(ev):
            self.stopped = True
        return dict(epoch=epoch, loss=loss, task_loss=task_loss, penalty=penalty, rate=rate, train_acc=ev.train_acc,
                    val_loss=ev.loss, val_acc=ev.val_acc, test_acc=ev.test_acc, **dict(zip(["distill"], distill)),
                    **extra)

    def _train_step(self, progress: int) -> tuple[float, ...]:
        """One full-batch step (:func:`train_epoch`) after ``progress`` epochs."""
        return train_epoch(self.model, self.opt, self.data, self.loss_cfg.weight(progress),
                           self.loss_cfg.rate_weight(progress), self.distill)

    def _evaluate(self) -> EvalResult:
        return evaluate(self.model, self.data, self.channel)

    def _measure_bits(self) -> dict[str, float]:
        return measure_bits(self.model, self.data, self.channel)

    def postfix(self) -> dict[str, float]:
        return {"best": self.best["val_acc"]}

    def log_line(self, row: Mapping[str, Any]) -> Optional[str]:
        if self.stopped:
            return f"early stop at epoch {self.epoch}: no val improvement for {self.train_cfg.patience} epochs"
        every = self.train_cfg.log_every
        if every and self.epoch % every == 0:
            return (f"epoch {self.epoch}/{self.train_cfg.epochs} loss {row['loss']:.4f} val_acc {row['val_acc']:.4f} "
                    f"(best {self.best['val_acc']:.4f} @ {self.best['epoch']})")
        return None

    def final_metrics(self) -> dict[str, Any]:
        best = dict(self.best)
        self.model.load_state_dict(best.pop("state"))
        return {"dataset": self.cfg.graph, "lam": self.loss_cfg.lam, "best_epoch": best["epoch"],
                "epochs_run": self.epoch, "val_acc": best["val_acc"], "test_acc": best["test_acc"],
                **self._measure_bits()}

    def state_dict(self) -> dict[str, Any]:
        state = {"epoch": self.epoch, "model": self.model.state_dict(), "optimizer": self.opt.state_dict(),
                 "best": self.best, "stopper": (self.stopper.wait, self.stopper.best_acc, self.stopper.best_loss),
                 "channel": self.channel.get_state()}
        if self.batches is not None:  # the batches' order and neighbour draws go on from here
            state["batches"] = self.batches.state_dict()
        return state

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        self.model.load_state_dict(state["model"])
        self.opt.load_state_dict(state["optimizer"])
        self.best, self.epoch = state["best"], int(state["epoch"])
        self.stopper.wait, self.stopper.best_acc, self.stopper.best_loss = state["stopper"]
        self.channel.set_state(state["channel"])
        if self.batches is not None:
            self.batches.load_state_dict(state["batches"])

    def model_state(self) -> dict[str, Any]:
        """The selected model (best validation epoch at the full lambda) and the channel's state."""
        return {"model": self.model.state_dict(), "channel": self.channel.get_state()}
