"""A Cora run split into ``P`` partitions, one process each: messages on cut edges cross as frames.

Every partition holds the model, the graph's edges (the shared topology), the shared seed, and the
features of its own nodes only (METIS parts of the graph, or contiguous blocks of node ids). Per layer
(of the GAT, GCN or GraphSAGE) it computes the messages of its nodes' out-links, sends those on cut
links to the partitions that own the receivers (one frame per link, :mod:`dcomm.link.frames`, in link
order), and runs the layer with the values it rebuilt from the frames it got in place of the links it
could not compute (:attr:`~dcomm.gnn.links.ChannelLinks.link_values`). The channel's noise is the one
the run's evaluations use (the replay draw of ``EVAL_SEED``), captured once per layer
(:attr:`~dcomm.gnn.links.ChannelLinks.link_eps`), so every partition's logits are those of the
whole graph in one process, and so are the predictions.
"""

from __future__ import annotations

import hashlib
import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar, Mapping

import numpy as np
import torch
from torch import Tensor
from torch_geometric.utils import remove_self_loops

from dcomm.checkpoint import MODEL_FILE, load_checkpoint
from dcomm.deploy.base import DeployError, Options, Score, Trained
from dcomm.graphs.partition import owners
from dcomm.link.faults import FaultConfig, link_seed
from dcomm.link.frames import body_bytes, pack_many, unpack


FAULTS_IN_ONE_PROCESS = "faults on a Cora run apply to every link in one process: dcomm-eval without --partitions"
SCORE = Score("test_acc", "test accuracy",
              "faults on every link of both layers, under the evaluations' dither; test accuracy")


@dataclass
class GraphRun(Trained):
    """A finished Cora run: its config objects, model (parameters loaded), channel and graph; it
    executes as graph partitions, one process each (``--partitions``, ``--partitioner``), and takes
    bit flips and erasures on every link in one process (``dcomm-eval``)."""

    options: ClassVar[frozenset[str]] = frozenset({"--partitions", "--partitioner", "--flip", "--flip-01",
                                                   "--flip-10", "--erase"})
    path: Path
    objs: dict[str, Any]
    model: Any
    channel: Any
    data: Any
    score: Score = SCORE

    def _parts(self, opts: Options, apart: bool) -> int:
        parts = opts.partitions if opts.partitions is not None else (2 if apart else 1)
        if not 1 <= parts <= self.data.num_nodes:
            raise DeployError(f"--partitions must be in 1..{self.data.num_nodes}, got {parts}")
        return parts

    def evaluate(self, opts: Options) -> dict[str, Any]:
        if opts.faults.active:
            if opts.partitions not in (None, 1):
                raise DeployError(FAULTS_IN_ONE_PROCESS)
            return evaluate_faults(self, faults=opts.faults, seed=opts.seed)
        return evaluate_graph(self, partitions=self._parts(opts, False), partitioner=opts.partitioner)

    def deploy(self, opts: Options) -> dict[str, Any]:
        if opts.faults.active:
            raise DeployError(FAULTS_IN_ONE_PROCESS)
        return deploy_graph(self, partitions=self._parts(opts, True), partitioner=opts.partitioner)

    def robustness(self, faults: FaultConfig, *, episodes: int, seed: int) -> dict[str, Any]:
        out = evaluate_faults(self, faults=faults, seed=seed)
        return {key: out[key] for key in ("test_acc", "val_acc", "erased", "received")}

    def summary(self, out: Mapping[str, Any]) -> str:
        return (f"{out['partitions']} partition(s), test accuracy {out['test_acc']:.4f}, {out['cut_links']} cut "
                f"links, {out['frame_bits']} frame bits on them, {len(out['processes'])} process(es)")


def load_graph_model(path: Path, objs: dict[str, Any], features: int, classes: int) -> tuple[Any, Any]:
    """The run's graph model (parameters loaded, eval mode) and channel, for ``features`` inputs and ``classes``."""
    from dcomm.channels import build_channel

    channel = build_channel(objs["channel"])
    model = objs["model"].build(features, classes, channel)
    state = load_checkpoint(path / MODEL_FILE, objs["task"].name)
    model.load_state_dict(state["model"])
    channel.set_state(state["channel"])
    return model.eval(), channel


def run_seed(path: Path) -> int:
    """The seed the run in ``path`` trained with (its ``metrics.json``, else its ``run_info.json``)."""
    for name, keys in (("metrics.json", ("seed",)), ("run_info.json", ("config", "seed"))):
        try:
            value: Any = json.loads((path / name).read_text())
            for key in keys:
                value = value[key]
            return int(value)
        except (OSError, ValueError, KeyError, TypeError):
            continue
    raise DeployError(f"{path}: no seed in metrics.json or run_info.json (a random split needs it)")


def load(path: Path, objs: dict[str, Any]) -> GraphRun:
    """The run with its graph, built from the run's ``task`` and ``data`` config as training built it
    (:func:`dcomm.graphs.build.build_graph`; the run's seed for a random split seeded by it)."""
    from dcomm.graphs.build import build_graph

    task = objs["task"]
    seed = run_seed(path) if task.split.kind == "random" and task.split.seed is None else 0
    data = build_graph(task, objs["data"], seed)
    model, channel = load_graph_model(path, objs, data.num_features, int(data.y.max()) + 1)
    return GraphRun(path, objs, model, channel, data)


class PartitionEnd:
    """Partition ``part`` of ``owner`` at execution: :meth:`send` and :meth:`receive` per layer."""

    def __init__(self, run: GraphRun, owner: Tensor, part: int, edge_index: Tensor, x_local: Tensor) -> None:
        from dcomm.tasks.cora.task import EVAL_SEED

        self.model, self.channel, self.part, self.owner = run.model, run.channel, part, owner
        self.edge_index = edge_index
        self.local = owner == part
        self.x = torch.zeros(owner.numel(), x_local.shape[-1])
        self.x[self.local] = x_local
        src, dst = remove_self_loops(edge_index)[0]  # the layers' links, in their order
        self.src_part, self.dst_part = owner[src], owner[dst]
        self.convs = [run.model.conv1, run.model.conv2]
        with torch.no_grad(), self.channel.replay(EVAL_SEED):  # the evaluations' noise (it depends on no value)
            run.model(self.x, edge_index)
        self.eps = [conv.messages.eps for conv in self.convs]
        self.stats = {"frames": 0, "frame_bytes": 0, "frame_bits": 0}
        others = [q for q in range(int(owner.max()) + 1) if q != part]
        self.out_rows = {q: r for q in others if (r := self._rows(part, q)).numel()}  # cut links, in link order
        self.in_rows = {q: r for q in others if (r := self._rows(q, part)).numel()}

    def _rows(self, sender: int, receiver: int) -> Tensor:
        return torch.nonzero((self.src_part == sender) & (self.dst_part == receiver)).squeeze(-1)

    def peers(self) -> tuple[list[int], list[int]]:
        """``(receivers, senders)``: the partitions this one has cut links to and from."""
        return list(self.out_rows), list(self.in_rows)

    @torch.no_grad()
    def send(self, layer: int, h: Tensor) -> dict[int, list[bytes]]:
        """Frames of this partition's cut out-links of ``layer`` for input ``h``, per receiving partition."""
        conv = self.convs[layer]
        conv.link_eps = self.eps[layer]
        try:
            conv(h, self.edge_index)
        finally:
            conv.link_eps = None
        sent = conv.messages.sent
        out = {}
        for q, rows in self.out_rows.items():
            out[q] = pack_many(self.channel, layer, sent[rows].reshape(rows.numel(), -1))
            self.stats["frames"] += len(out[q])
            self.stats["frame_bytes"] += sum(map(len, out[q]))
            self.stats["frame_bits"] += 8 * sum(body_bytes(f) for f in out[q])
        return out

    @torch.no_grad()
    def receive(self, layer: int, h: Tensor, inbox: dict[int, list[bytes]]) -> Tensor:
        """The layer's output ``(N, ...)`` (valid on this partition's nodes) with the cut in-links'
        values rebuilt from the frames in ``inbox``."""
        conv, eps = self.convs[layer], self.eps[layer]
        shape = conv.messages.sent.shape[1:]
        rows, values = [], []
        for q, frames in sorted(inbox.items()):
            r = self.in_rows.get(q, torch.zeros(0, dtype=torch.long))
            got = [unpack(self.channel, f, shape.numel(), layer) for f in frames]
            if len(got) != r.numel() or any(g is None for g in got):
                raise RuntimeError(f"partition {self.part}: bad frames from partition {q} at layer {layer}")
            sent = torch.stack([g[1] for g in got]).reshape(-1, *shape)
            rows.append(r)
            values.append(self.channel.receive(sent, None if eps is None else eps[r]))
        conv.link_eps = eps
        conv.link_values = (torch.cat(rows), torch.cat(values)) if rows else None
        try:
            return conv(h, self.edge_index)
        finally:
            conv.link_eps, conv.link_values = None, None

    def hidden(self, out: Tensor) -> Tensor:
        """The second layer's input from the first's output (the model's activation, e.g. the GAT's ELU;
        eval-mode dropout is the identity), zero off this partition."""
        return self.model.activation(out) * self.local.unsqueeze(-1)


def _result(run: GraphRun, logits: Tensor, owner: Tensor, stats: list[dict[str, int]], pids: list[int],
            seconds: float, partitioner: str = "blocks") -> dict[str, Any]:
    data, pred = run.data, logits.argmax(-1)
    src, dst = remove_self_loops(data.edge_index)[0]
    parts = int(owner.max()) + 1
    acc = lambda m: float((pred[m] == data.y[m]).float().mean())  # noqa: E731
    return {"run": str(run.path), "task": run.task, "channel": run.channel.label(), "partitions": parts,
            "partitioner": partitioner,
            "nodes": int(data.num_nodes), "links": int(src.numel()), "cut_links": int((owner[src] != owner[dst]).sum()),
            "val_acc": acc(data.val_mask), "test_acc": acc(data.test_mask),
            "predictions_sha256": hashlib.sha256(pred.to(torch.int16).numpy().tobytes()).hexdigest(),
            **{k: sum(s[k] for s in stats) for k in ("frames", "frame_bytes", "frame_bits")},
            "processes": pids, "seconds": seconds}


def evaluate_graph(run: GraphRun, *, partitions: int = 1, partitioner: str = "blocks") -> dict[str, Any]:
    """Every partition in this process, their frames handed over in memory."""
    import os

    start = time.perf_counter()
    data = run.data
    owner = owners(data.num_nodes, partitions, data.edge_index, partitioner)
    ends = [PartitionEnd(run, owner, p, data.edge_index, data.x[owner == p]) for p in range(partitions)]
    h = [e.x for e in ends]
    logits = torch.zeros(data.num_nodes, int(data.y.max()) + 1)
    for layer in range(2):
        sent = [e.send(layer, x) for e, x in zip(ends, h)]
        outs = [e.receive(layer, x, {q: sent[q][e.part] for q in e.peers()[1]}) for e, x in zip(ends, h)]
        h = [e.hidden(o) for e, o in zip(ends, outs)]
    for e, o in zip(ends, outs):
        logits[e.local] = o[e.local]
    return _result(run, logits, owner, [e.stats for e in ends], [os.getpid()], time.perf_counter() - start,
                   partitioner)


@torch.no_grad()
def evaluate_faults(run: GraphRun, *, faults: FaultConfig, seed: int) -> dict[str, Any]:
    """The whole graph in this process with ``faults`` on every link (each layer's faults drawn from
    ``link_seed(seed, FAULTS, layer)``), under the evaluations' noise: accuracy, and the fraction of
    links erased."""
    import os

    from dcomm.deploy.agent import FAULTS
    from dcomm.tasks.cora.task import EVAL_SEED

    start = time.perf_counter()
    convs = [run.model.conv1, run.model.conv2]
    try:
        for layer, conv in enumerate(convs):
            conv.faults, conv.erased = (faults if faults.active else None), 0
            conv.fault_uniform = np.random.Generator(np.random.PCG64(link_seed(seed, FAULTS, layer))).random
        with run.channel.replay(EVAL_SEED):
            logits = run.model(run.data.x, run.data.edge_index)
        erased = sum(conv.erased for conv in convs)
    finally:
        for conv in convs:
            conv.faults, conv.fault_uniform = None, None
    out = _result(run, logits, torch.zeros(run.data.num_nodes, dtype=torch.long),
                  [{"frames": 0, "frame_bytes": 0, "frame_bits": 0}], [os.getpid()], time.perf_counter() - start)
    out.update(faults=faults.label(), seed=seed, erased=erased, received=2 * out["links"])
    return out


def partition_main(world: str, index: int, run_dir: str) -> None:
    """One partition's process: get its nodes' features from the world, exchange cut-link frames per
    layer with the other partitions, and answer with its nodes' logits."""
    from dcomm.deploy.transport import Worker
    from dcomm.deploy.base import run_objects

    torch.set_num_threads(1)
    path = Path(run_dir)
    objs = run_objects(path)
    worker = Worker(world, index, ())
    try:
        msg = worker.command()
        owner = torch.from_numpy(np.frombuffer(msg[1], dtype=np.int64).copy())
        edge_index = torch.from_numpy(np.frombuffer(msg[2], dtype=np.int64).copy()).view(2, -1)
        x_local = torch.from_numpy(np.frombuffer(msg[3], dtype=np.float32).copy()).view(int(msg[4]), -1)
        model, channel = load_graph_model(path, objs, x_local.shape[-1], int(msg[5]))
        run = GraphRun(path, objs, model, channel, None)
        end = PartitionEnd(run, owner, index, edge_index, x_local)
        receivers, senders = end.peers()
        h = end.x
        for layer in range(2):
            frames = end.send(layer, h)
            for q in receivers:
                worker.send(q, layer, frames[q])
            out = end.receive(layer, h, worker.receive(senders, layer))
            h = end.hidden(out)
        worker.reply(b"logits", out[end.local].contiguous().numpy().tobytes())
        if worker.command()[0] == b"stop":
            worker.reply(b"stats", json.dumps({**end.stats, **worker.counts}).encode())
    finally:
        worker.close()


def deploy_graph(run: GraphRun, *, partitions: int, partitioner: str = "blocks") -> dict[str, Any]:
    """The run's graph split into ``partitions`` processes; the world only hands out features and
    gathers logits."""
    from dcomm.deploy.transport import TRANSPORT, World

    start = time.perf_counter()
    data = run.data
    owner = owners(data.num_nodes, partitions, data.edge_index, partitioner)
    classes = int(data.y.max()) + 1
    world = World(partition_main, partitions, lambda i: (str(run.path),), "dcomm-partition")
    try:
        edges = data.edge_index.contiguous().numpy().astype(np.int64).tobytes()
        commands = {p: [b"part", owner.numpy().astype(np.int64).tobytes(), edges,
                        data.x[owner == p].contiguous().numpy().astype(np.float32).tobytes(),
                        str(int((owner == p).sum())).encode(), str(classes).encode()] for p in range(partitions)}
        replies = world.ask(commands, "logits of every partition")
        stats = world.stop()
    finally:
        world.close()
    logits = torch.zeros(data.num_nodes, classes)
    for p, parts in replies.items():
        logits[owner == p] = torch.from_numpy(np.frombuffer(parts[-1], dtype=np.float32).copy()).view(-1, classes)
    out = _result(run, logits, owner, list(stats.values()), world.pids, time.perf_counter() - start, partitioner)
    out["transport"] = TRANSPORT
    for key in ("socket_bytes", "zmtp_header_bytes", "parts"):
        out[key] = sum(s[key] for s in stats.values())
    return out


__all__ = ["GraphRun", "PartitionEnd", "SCORE", "deploy_graph", "evaluate_faults", "evaluate_graph", "load",
           "load_graph_model", "partition_main"]
