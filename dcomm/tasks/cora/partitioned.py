"""Partition-parallel training of the graph task (``train.partitions=P``): P ranks over gloo on 127.0.0.1.

The graph is cut into ``P`` parts (:func:`dcomm.graphs.partition.owners`, METIS by default). Rank ``r``
holds the features, labels and loss of the nodes of part ``r``; the model and optimizer are replicated.
Per layer each rank computes the channel's messages of its own senders, sends those on cut links to
the ranks that hold their receivers as the channel's coded stream (``train.wire``,
:mod:`dcomm.gnn.cut_codec`), and rebuilds the messages it receives with the same prior and the shared
dither (:class:`dcomm.gnn.exchange.CutExchange`); backward, the received values' 32-bit gradients go back. Every rank runs each layer over the whole graph's shape, the nodes it
does not hold at zero, so each random draw (dropout masks, the GAT's attention dropout, the channel's
dither) is the single process's draw, drawn alike on every rank from the same generator state: exact,
at the price of each rank computing (and drawing) the whole graph's tensors; only the cut links' messages
cross. The loss is each rank's sum over its training nodes divided by the global count, the penalty and
rate terms each rank's share (:attr:`dcomm.gnn.links.EdgeMessages.owned`); gradients, the priors' symbol
counts and the logged values are summed over the ranks.

Rank 0 is the runner's process (:class:`dcomm.runner.Experiment`): it spawns the other ranks when the
task is built, and every :meth:`~dcomm.tasks.base.Task.train_iteration`, resume
(:meth:`~PartitionedCoraTask.load_state_dict`) and :meth:`~PartitionedCoraTask.final_metrics` is first
broadcast to them as a command (with rank 0's torch generator state), so logging, model selection, early
stopping, checkpoints and ``metrics.json`` stay the runner's, exactly as in one process. See
``docs/distributed.md``.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import sys
import tempfile
import threading
import time
import weakref
from typing import Any, Iterator, Mapping, Optional

import torch
import torch.nn.functional as F

from dcomm.channels import Transmission, build_channel
from dcomm.gnn.exchange import KINDS, CutExchange
from dcomm.gnn.links import EdgeMessages
from dcomm.graphs.build import build_graph
from dcomm.graphs.partition import owners
from dcomm.link.gloo import GlooWire, gloo_failure
from dcomm.link.watchdog import GRACE_S, LostRank, Watchdog, wait_lost
from dcomm.losses import add_weighted
from dcomm.tasks.base import Objects
from dcomm.tasks.cora.task import EVAL_SEED, CoraTask, EvalResult, measure_bits

JOIN_S = 30.0  # how long rank 0 waits for the other ranks to exit after the last command
#: an epoch's wall time on each rank, split: its share outside gloo and the codec, the cut links' encoding and
#: decoding (:class:`~dcomm.gnn.exchange.CutExchange`), and gloo's calls and waits (the throttle included)
PHASES = ("compute", "codec", "comm")


def rank_context(mp: Any) -> Any:
    """How ranks start: forked from a server process that imported this module once (multiprocessing's
    ``forkserver``, preloaded), so a rank starts in well under a second instead of importing torch and
    dcomm again, and a process that trains several partitioned runs (a sweep, a resume) pays the import
    once; rank 0's own state (threads, gloo) never reaches a rank. Where there is no ``fork``, or the
    temporary folder's path is too long for the server's socket, ``spawn``."""
    # the server listens on a Unix socket in the temporary folder, whose path must fit AF_UNIX's 108 bytes
    socket_path = len(os.path.join(tempfile.gettempdir(), "pymp-xxxxxxxx", "listener-xxxxxxxx"))
    if "forkserver" not in mp.get_all_start_methods() or socket_path > 100:
        return mp.get_context("spawn")
    ctx = mp.get_context("forkserver")
    ctx.set_forkserver_preload([__name__])
    return ctx


class PartitionedCoraTask(CoraTask):
    """The graph task on rank ``wire.rank`` of ``wire.world``; rank 0's instance is the runner's task.

    Args (beyond :class:`~dcomm.tasks.cora.task.CoraTask`'s): ``wire`` (this rank's
    :class:`~dcomm.link.gloo.GlooWire`), ``owner`` (each node's rank ``(N,)``), and on rank 0 the spawned
    ranks' processes and the rendezvous folder, which :meth:`close` ends and removes.
    """

    def __init__(self, objs: Objects, data, channel, model, opt, wire: GlooWire, owner: torch.Tensor,
                 processes: Optional[list] = None, store_dir: Optional[str] = None) -> None:
        super().__init__(objs, data, channel, model, opt)
        self.wire, self.owner = wire, owner
        self.rank = wire.rank
        self.owned = owner == self.rank
        self.x = data.x * self.owned.unsqueeze(-1).to(data.x.dtype)  # the features this rank holds; zeros elsewhere
        self.masks = {k: getattr(data, f"{k}_mask") for k in ("train", "val", "test")}
        self.counts = {k: int(m.sum()) for k, m in self.masks.items()}  # global counts: every rank knows the split
        self.local = {k: m & self.owned for k, m in self.masks.items()}
        self.convs = [model.conv1, model.conv2]
        wire_format = objs["train"].wire
        for layer, conv in enumerate(self.convs):
            conv.link_exchange = CutExchange(wire, owner, channel, layer, conv.codec.prior, wire_format)
            conv.link_owned = self.owned.to(torch.float32)
        self.wire_bytes: dict[str, int] = {}
        if wire.world > 1:  # train.csv: each rank's seconds per phase
            self.fields = [*self.fields, *(f"seconds_{ph}_{r}" for r in range(wire.world) for ph in PHASES)]
        self._seconds: list[dict[str, float]] = []  # the rows' seconds, for metrics.json
        self.forward_bytes: dict[str, int] = {}  # the last whole-graph measurement's forward (final_metrics)
        self._processes = processes or []
        # rank 0 watches the other ranks: one that is lost ends the run (LostRank, _guard), and the others
        # are ended after a grace if they did not see it themselves (rank_main watches on the other ranks)
        survivors = self._processes  # the callback holds the processes, not the task (which a finalizer ends)
        self._watchdog = (Watchdog(wire.pids, 0, lambda lost: _end_survivors(survivors))
                          if self.rank == 0 and wire.world > 1 else None)
        # rank 0 ends the run (the other ranks leave the group when rank 0 says stop: rank_main); a task
        # dropped before its end (an error, a Ctrl-C) ends the other ranks at once, at the latest at exit
        self._end = (wire if self.rank == 0 else None, self._processes, store_dir, self._watchdog)
        self._closer = weakref.finalize(self, _close, *self._end, 0.0)
        for tensor in model.state_dict().values():  # every rank starts from rank 0's parameters and priors
            wire.broadcast_(tensor)

    # -- building ---------------------------------------------------------------------------------
    @classmethod
    def from_config(cls, objs: Objects, seed: int) -> "PartitionedCoraTask":
        """Rank 0: cut the graph, spawn ranks ``1..P-1`` (each builds its own task) and join them."""
        import torch.multiprocessing as mp

        train = objs["train"]
        data = build_graph(objs["task"], objs["data"], seed)
        world = int(train.partitions)
        if world > data.num_nodes:
            raise ValueError(f"train.partitions={world} exceeds the graph's {data.num_nodes} nodes")
        owner = owners(data.num_nodes, world, data.edge_index, train.partitioner)
        store_dir = tempfile.mkdtemp(prefix="dcomm-ranks-")
        store = os.path.join(store_dir, "store")
        ctx = rank_context(mp)
        processes = [ctx.Process(target=rank_main, args=(dict(objs), seed, rank, world, store, owner),
                                 name=f"dcomm-rank-{rank}", daemon=True) for rank in range(1, world)]
        for p in processes:
            p.start()
        try:
            return cls._build(objs, seed, GlooWire(store, 0, world, link_mbit=train.link_mbit), owner, data, processes,
                              store_dir)
        except BaseException:
            _close(None, processes, store_dir, None, 0.0)
            raise

    @classmethod
    def _build(cls, objs: Objects, seed: int, wire: GlooWire, owner: torch.Tensor, data=None,
               processes: Optional[list] = None, store_dir: Optional[str] = None) -> "PartitionedCoraTask":
        """The task of ``wire.rank``, built as :meth:`CoraTask.from_config` builds it (same draws)."""
        if data is None:
            data = build_graph(objs["task"], objs["data"], seed)
        channel = build_channel(objs["channel"])
        model = objs["model"].build(data.num_features, int(data.y.max()) + 1, channel, objs.get("faults"))
        train = objs["train"]
        opt = torch.optim.Adam(model.parameters(), lr=train.lr, weight_decay=train.weight_decay)
        return cls(objs, data, channel, model, opt, wire, owner, processes, store_dir)

    # -- rank 0's commands ---------------------------------------------------------------------
    def _command(self, *cmd: Any) -> None:
        if self.rank == 0:
            self.wire.broadcast_object(cmd)

    @contextlib.contextmanager
    def _guard(self) -> Iterator[None]:
        """A failed gloo call whose cause is a lost rank raises :class:`LostRank` (the run's one line)."""
        try:
            yield
        except RuntimeError as exc:
            lost = wait_lost(self.wire.pids, self.rank, GRACE_S if gloo_failure(exc) else 0.0) \
                if self.wire.world > 1 else None
            if lost is None:
                raise
            raise LostRank(lost, self.wire.pids[lost], self.rank) from exc

    def train_iteration(self) -> dict[str, Any]:
        with self._guard():
            self._command("train", torch.get_rng_state())
            start, seconds = time.perf_counter(), dict(self.wire.seconds)
            before = self._counters()
            row = super().train_iteration()
            self.wire_bytes = {k: v - before.get(k, 0) for k, v in self._counters().items()}
            if self.wire.world > 1:
                row.update(self._split(time.perf_counter() - start, seconds))
        return row

    def _split(self, wall: float, before: Mapping[str, float]) -> dict[str, float]:
        """Each rank's seconds per :data:`PHASES` since ``before`` (:attr:`GlooWire.seconds`), of ``wall`` here."""
        spent = {ph: self.wire.seconds[ph] - before.get(ph, 0.0) for ph in PHASES[1:]}
        table = torch.zeros(self.wire.world, len(PHASES), dtype=torch.float64)
        table[self.rank] = torch.tensor([wall - sum(spent.values()), *spent.values()], dtype=torch.float64)
        table = self.wire.allreduce_(table)
        split = {f"seconds_{ph}_{r}": float(table[r, i]) for r in range(self.wire.world) for i, ph in enumerate(PHASES)}
        self._seconds.append(split)
        return split

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        with self._guard():
            self._command("load", dict(state))
            super().load_state_dict(state)

    def final_metrics(self) -> dict[str, Any]:
        with self._guard():
            return self._final_metrics()

    def _final_metrics(self) -> dict[str, Any]:
        self._command("final")
        metrics = super().final_metrics()
        if self.wire.world > 1:
            metrics["partitions"] = self.wire.world
            metrics["cut_links"] = [int(n) for n in self._sum([float(e.cut.incoming.numel() if e.cut else 0)
                                                               for e in self._exchanges()])]  # per layer, both ways
            metrics["wire_bytes_per_epoch"] = self.wire_bytes  # the last epoch's: a training step and an evaluation
            metrics["wire_bytes_per_forward"] = self.forward_bytes  # the selected model's, at the measured draw
            if self._seconds:  # the epochs this process trained (since a resume)
                metrics["seconds_per_epoch"] = {k: sum(s[k] for s in self._seconds) / len(self._seconds)
                                                for k in self._seconds[0]}
        if self.rank == 0:
            self._command("stop")
            self._stop_watching()
            self.close()
        return metrics

    def _stop_watching(self) -> None:
        """Every rank: watch the others no more, then wait until all do (the ranks may exit one by one)."""
        if self._watchdog is not None:
            self._watchdog.stop()
        self._sum([0.0])

    def close(self) -> None:
        """Rank 0: wait for the other ranks to exit (then end any left), leave the group, remove the store."""
        if self._closer.detach() is not None:
            _close(*self._end, JOIN_S)

    # -- the distributed pieces ------------------------------------------------------------------
    def _exchanges(self) -> list[CutExchange]:
        return [conv.link_exchange for conv in self.convs]

    def _counters(self) -> dict[str, int]:
        """Bytes every rank handed to gloo so far, per ``<kind>_<from>_to_<to>`` (summed over the ranks)."""
        world = self.wire.world
        table = torch.zeros(len(KINDS), world, world, dtype=torch.float64)
        for (peer, kind), n in self.wire.sent.items():
            table[KINDS.index(kind), self.rank, peer] += n
        self.wire.allreduce_(table)
        return {f"{kind}_{a}_to_{b}": int(table[i, a, b]) for i, kind in enumerate(KINDS)
                for a in range(world) for b in range(world) if a != b and table[i, a, b]}

    def _sum(self, values: list[float], dtype: torch.dtype = torch.float64) -> list[float]:
        return self.wire.allreduce_(torch.tensor(values, dtype=dtype)).tolist()

    def _train_step(self, progress: int) -> tuple[float, ...]:
        """:func:`~dcomm.tasks.cora.task.train_epoch` on this rank's part; the gradients, logged values and
        the priors' counts summed over the ranks."""
        model, opt, lam, rate = self.model, self.opt, self.loss_cfg.weight(progress), self.loss_cfg.rate_weight(progress)
        model.train()
        opt.zero_grad()
        logits = model(self.x, self.data.edge_index)
        mask = self.local["train"]
        loss = task_loss = F.cross_entropy(logits[mask], self.data.y[mask], reduction="sum") / self.counts["train"]
        loss, terms = add_weighted(loss, ((lam, model.penalty), (rate, model.rate)))
        loss.backward()
        grads = [p.grad for p in model.parameters() if p.grad is not None]  # None alike on every rank
        if self.wire.world > 1 and grads:
            flat = self.wire.allreduce_(torch.cat([g.reshape(-1) for g in grads]))
            for g, part in zip(grads, flat.split([g.numel() for g in grads])):
                g.copy_(part.view_as(g))
        opt.step()
        self._update_priors()
        return tuple(self._sum([loss.item(), task_loss.item(), *terms]))

    def _update_priors(self) -> None:
        """Each layer's priors fitted to the whole graph's symbol counts: each rank counts its senders'
        links, the counts are summed (what :meth:`EdgeMessages.update_prior` fits in one process)."""
        for m in self.model.messages():
            if not m.links:
                continue
            for prior in (m.prior, m.rate_prior):
                if prior is not None:
                    counts = self.channel.symbol_counts(m.nodes, len(prior.shape), m.weight)
                    prior.fit_counts(self.wire.allreduce_(counts.contiguous()))
        self._check_priors()

    def _check_priors(self) -> None:
        """Raise unless every rank holds the same priors (:meth:`GlooWire.identical`): the receivers decode
        the entropy-coded streams with them."""
        if self.wire.world > 1 and not self.wire.identical(
                buf for m in self.model.messages() for prior in (m.prior, m.rate_prior) if prior is not None
                for buf in prior.state_dict().values()):
            raise RuntimeError(f"dcomm: the priors differ across the ranks after an update (rank {self.rank})")

    @torch.no_grad()
    def _evaluate(self) -> EvalResult:
        model = self.model
        model.eval()
        with self.channel.replay(EVAL_SEED):
            logits = model(self.x, self.data.edge_index)
        y, local = self.data.y, self.local
        val = F.cross_entropy(logits[local["val"]], y[local["val"]], reduction="sum") / self.counts["val"]
        loss = self.wire.allreduce_(val.reshape(1))
        correct = self._sum([float((logits[local[k]].argmax(-1) == y[local[k]]).sum()) for k in ("val", "test", "train")])
        acc = [float(torch.tensor(c, dtype=torch.float32) / self.counts[k]) for c, k in zip(correct, ("val", "test", "train"))]
        return EvalResult(float(loss), *acc)

    def _measure_bits(self) -> dict[str, float]:
        return measure_bits(self.model, self.data, self.channel, self._whole_messages)

    def _whole_messages(self) -> list[EdgeMessages]:
        """An eval-mode forward on every rank, then each layer's messages of the whole graph on every rank:
        each rank's senders' rows, the others' zeros, summed over the ranks (exact: one rank per row)."""
        before = self._counters()
        self.model(self.x, self.data.edge_index)
        self.forward_bytes = {k: v - before.get(k, 0) for k, v in self._counters().items() if v - before.get(k, 0)}
        out = []
        for m in self.model.messages():
            t = m.transmission
            assert t is not None and m.sent is not None
            link = self.owned[m.src]
            keep = lambda v, rows: self.wire.allreduce_(  # noqa: E731
                torch.where(rows.view(-1, *[1] * (v.dim() - 1)), v, torch.zeros((), dtype=v.dtype)).contiguous())
            nodes, value = keep(m.nodes, self.owned), keep(m.value, link)
            sent = keep(m.sent, link)
            whole = Transmission(value=value, symbols=None if t.symbols is None else sent, eps=m.eps)
            out.append(EdgeMessages(self.channel, nodes, m.src, m.elements, sent, m.prior, value, m.eps, None,
                                    m.rate_prior, whole))
        return out


def _close(wire: Optional[GlooWire], processes: list, store_dir: Optional[str], watchdog: Optional[Watchdog] = None,
           wait_s: float = JOIN_S) -> None:
    if watchdog is not None:
        watchdog.stop()
    end = time.monotonic() + wait_s
    for p in processes:
        p.join(max(0.0, end - time.monotonic()))
    for p in processes:
        if p.is_alive():
            p.terminate()
    for p in processes:
        p.join(JOIN_S)
    if wire is not None:
        wire.close()
    if store_dir is not None:
        shutil.rmtree(store_dir, ignore_errors=True)


def _end_survivors(processes: list, grace_s: float = GRACE_S) -> None:
    """Rank 0's watchdog, a rank lost: give the others ``grace_s`` to see it and end themselves, then end
    them (rank 0's own gloo call then fails, and :meth:`PartitionedCoraTask._guard` reports the lost rank)."""
    end = time.monotonic() + grace_s
    for p in processes:
        p.join(max(0.0, end - time.monotonic()))
    for p in processes:
        if p.is_alive():
            p.terminate()


_ENDING = threading.Lock()


def _lost(rank: int, pids: Mapping[int, int], lost: int, store: str) -> None:
    """Rank ``rank`` (>= 1) ends at once, rank ``lost`` gone: quietly when it is rank 0 (the run's owner, whose
    end ends the run; its rendezvous folder, ``store``'s, goes too), else with the run's one line on stderr."""
    _ENDING.acquire()  # once: the watchdog and the main thread may both get here
    if lost != 0:
        sys.stderr.write(f"dcomm: error: {LostRank(lost, pids[lost], rank)}\n")
        sys.stderr.flush()
    else:
        shutil.rmtree(os.path.dirname(store), ignore_errors=True)
    os._exit(1)


def rank_main(objs: dict[str, Any], seed: int, rank: int, world: int, store: str, owner: torch.Tensor) -> None:
    """Rank ``rank`` (>= 1): build the task as rank 0 did, then follow rank 0's commands until ``stop``; a
    lost rank ends this one within :data:`~dcomm.link.watchdog.PERIOD_S` (:func:`_lost`)."""
    import signal

    from dcomm.registry import load_plugins

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # a Ctrl-C is rank 0's to handle: it ends this rank
    torch.set_num_threads(1)
    load_plugins()
    torch.manual_seed(seed)
    wire = GlooWire(store, rank, world, link_mbit=objs["train"].link_mbit)
    watchdog = Watchdog(wire.pids, rank, lambda lost: _lost(rank, wire.pids, lost, store))
    try:
        task = PartitionedCoraTask._build(objs, seed, wire, owner)
        task._watchdog = watchdog
        while True:
            cmd = wire.broadcast_object()
            if cmd[0] == "train":
                torch.set_rng_state(cmd[1])
                task.train_iteration()
            elif cmd[0] == "load":
                task.load_state_dict(cmd[1])
            elif cmd[0] == "final":
                task.final_metrics()
            elif cmd[0] == "stop":
                task._stop_watching()
                break
    except Exception as exc:
        lost = wait_lost(wire.pids, rank, GRACE_S if gloo_failure(exc) else 0.0)
        if lost is None:
            raise
        _lost(rank, wire.pids, lost, store)
    finally:
        watchdog.stop()
        wire.close()


__all__ = ["PartitionedCoraTask", "rank_main"]
