"""Cora: a GAT whose neighbours exchange only channel messages; accuracy against bits per edge."""

from __future__ import annotations

import logging
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Optional

import torch
import torch.nn.functional as F

from dcomm.channels import Channel, RealChannel, build_channel
from dcomm.checkpoint import (CHECKPOINT, MODEL_FILE, Every, channel_state, load_checkpoint, rng_state,
                              save_checkpoint, set_channel_state, set_rng_state)
from dcomm.channels.real import FLOAT_BITS
from dcomm.coding import decode_stream, encode_stream
from dcomm.data import load_planetoid
from dcomm.gnn import ChannelGAT
from dcomm.io import CsvWriter, write_json
from dcomm.tracking import Tracker, postfix, progress_bar

log = logging.getLogger(__name__)
EVAL_SEED = 12345  # evaluations reuse one dither draw, so they are comparable across epochs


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
def evaluate(model: ChannelGAT, data) -> EvalResult:
    """Eval-mode forward with a fixed dither draw (the global RNG is left untouched)."""
    model.eval()
    with torch.random.fork_rng():
        torch.manual_seed(EVAL_SEED)
        logits = model(data.x, data.edge_index)
    loss = float(F.cross_entropy(logits[data.val_mask], data.y[data.val_mask]))
    return EvalResult(
        loss, *(_accuracy(logits, data.y, m) for m in (data.val_mask, data.test_mask, data.train_mask))
    )


@torch.no_grad()
def measure_bits(model: ChannelGAT, data, channel: Channel) -> dict[str, float]:
    """Expected (exact), payload (counted) and wire (encoded for real) bits per edge."""
    model.eval()
    with torch.random.fork_rng():
        torch.manual_seed(EVAL_SEED)
        model(data.x, data.edge_index)
    msgs = model.messages()
    edges = msgs[0].payload_bits.numel()
    elements = sum(m.elements for m in msgs)
    out = {
        "edges": edges,
        "elements_per_edge": elements,
        "expected_bits_per_edge": sum(float(m.expected_bits.mean()) for m in msgs),
        "payload_bits_per_edge": sum(float(m.payload_bits.mean()) for m in msgs),
    }
    if isinstance(channel, RealChannel) or msgs[0].symbols is None:
        out["wire_bits_per_edge"] = float(FLOAT_BITS * elements) if isinstance(channel, RealChannel) else 0.0
        return out
    wire = 0
    for m in msgs:
        stream = encode_stream(m.symbols, channel.levels)
        decoded, _ = decode_stream(stream)
        if not torch.equal(decoded, m.symbols.reshape(-1).cpu()):
            raise RuntimeError("wire round trip failed")  # a bug, never a user error
        wire += 8 * len(stream)
    out["wire_bits_per_edge"] = wire / edges
    return out


def train_epoch(model: ChannelGAT, opt: torch.optim.Optimizer, data, lam: float) -> tuple[float, float, float]:
    """One full-batch Adam step; returns (loss, task loss, penalty)."""
    model.train()
    opt.zero_grad()
    logits = model(data.x, data.edge_index)
    task_loss = F.cross_entropy(logits[data.train_mask], data.y[data.train_mask])
    if lam:
        penalty = model.penalty()
        loss = task_loss + lam * penalty
    else:  # logged (a bits proxy) but kept out of the graph
        with torch.no_grad():
            penalty = model.penalty()
        loss = task_loss
    loss.backward()
    opt.step()
    return loss.item(), task_loss.item(), penalty.item()


def run(objs: dict[str, Any], out_dir: Path, seed: int, *, resume: bool = False,
        info: Optional[dict[str, Any]] = None, progress: Optional[bool] = None) -> dict[str, Any]:
    """Train and evaluate one configuration; write ``train.csv``, logs and ``metrics.json``.

    Every ``train.checkpoint_every`` epochs the whole training state goes to ``checkpoint.pt``;
    ``resume=True`` continues from it (``train.csv`` cut back to its epoch), bit for bit on CPU.
    ``info`` is the run's record for the loggers, ``progress`` forces the bar on or off.
    """
    task, chan_cfg, loss_cfg, model_cfg, train = (objs[k] for k in ("task", "channel", "loss", "model", "train"))
    if train.threads:
        torch.set_num_threads(train.threads)
    torch.manual_seed(seed)
    data = load_planetoid(task.dataset, objs["data"].root, objs["data"].seed_dir, objs["data"].verify)[0]
    channel = build_channel(chan_cfg)
    model = ChannelGAT(data.num_features, int(data.y.max()) + 1, channel, model_cfg)
    opt = torch.optim.Adam(model.parameters(), lr=train.lr, weight_decay=train.weight_decay)
    fields = ["epoch", "loss", "task_loss", "penalty", "train_acc", "val_loss", "val_acc", "test_acc"]
    best: dict[str, Any] = {"val_acc": -1.0, "epoch": 0}
    stopper = EarlyStopping(train.patience)
    start, elapsed = 0, 0.0
    state = load_checkpoint(out_dir / CHECKPOINT, "cora") if resume and (out_dir / CHECKPOINT).is_file() else None
    if state is not None:
        model.load_state_dict(state["model"])
        opt.load_state_dict(state["optimizer"])
        best, start, elapsed = state["best"], state["epoch"], state["seconds"]
        stopper.wait, stopper.best_acc, stopper.best_loss = state["stopper"]
        set_channel_state(channel, state["channel"])
        set_rng_state(state["rng"])  # last: building the model above drew from the generator
        log.info("resuming %s at epoch %d (best val_acc %.4f @ %d)", out_dir, start, best["val_acc"], best["epoch"])
    with Tracker(objs.get("logger"), out_dir, info, state["tracker"] if state else None) as tracker:
        every = Every(train.checkpoint_every)
        epoch = start
        t0 = time.perf_counter() - elapsed
        with CsvWriter(out_dir / "train.csv", fields, keep_rows=start if state else None) as csv, \
                progress_bar(progress, total=train.epochs, initial=start, desc=f"cora {chan_cfg.name}",
                             unit="epoch") as bar:
            for epoch in range(start + 1, train.epochs + 1):
                loss, task_loss, penalty = train_epoch(model, opt, data, loss_cfg.weight(epoch - 1))
                ev = evaluate(model, data)
                row = dict(epoch=epoch, loss=loss, task_loss=task_loss, penalty=penalty, train_acc=ev.train_acc,
                           val_loss=ev.loss, val_acc=ev.val_acc, test_acc=ev.test_acc)
                csv.write(**row)
                tracker.log(row, step=epoch)
                # Model selection and early stopping count only epochs trained at the full lambda
                # (after loss.delay + loss.ramp), so a delayed penalty cannot select an unpenalized model.
                full = loss_cfg.weight(epoch - 1) >= loss_cfg.lam
                if full and ev.val_acc > best["val_acc"]:
                    best = {"epoch": epoch, "val_acc": ev.val_acc, "test_acc": ev.test_acc,
                            "state": {k: v.clone() for k, v in model.state_dict().items()}}
                bar.update(1)
                bar.set_postfix_str(postfix(val=ev.val_acc, best=best["val_acc"]), refresh=False)
                if full and stopper.stop(ev):
                    log.info("early stop at epoch %d: no val improvement for %d epochs", epoch, train.patience)
                    break
                if train.log_every and epoch % train.log_every == 0:
                    log.info("epoch %d/%d loss %.4f val_acc %.4f (best %.4f @ %d)", epoch, train.epochs,
                             loss, ev.val_acc, best["val_acc"], best["epoch"])
                if every.due(epoch):
                    save_checkpoint(out_dir / CHECKPOINT, {
                        "kind": "cora", "epoch": epoch, "seconds": time.perf_counter() - t0,
                        "model": model.state_dict(), "optimizer": opt.state_dict(), "best": best,
                        "stopper": (stopper.wait, stopper.best_acc, stopper.best_loss),
                        "channel": channel_state(channel), "rng": rng_state(), "tracker": tracker.state_dict()})
        model.load_state_dict(best.pop("state"))
        metrics = {
            "task": task.name, "dataset": task.dataset, "channel": chan_cfg.name,
            "levels": getattr(chan_cfg, "levels", None), "lam": loss_cfg.lam, "seed": seed,
            "best_epoch": best["epoch"], "epochs_run": epoch, "val_acc": best["val_acc"], "test_acc": best["test_acc"],
            **measure_bits(model, data, channel),
            "train_seconds": time.perf_counter() - t0,
            "config": {"model": asdict(model_cfg), "train": asdict(train)},
        }
        tracker.log_final(metrics)
    # the selected model (best validation epoch at the full lambda): load_checkpoint(path, "cora")
    save_checkpoint(out_dir / MODEL_FILE, {"kind": "cora", "model": model.state_dict(),
                                           "channel": channel_state(channel)})
    write_json(out_dir / "metrics.json", metrics)
    (out_dir / CHECKPOINT).unlink(missing_ok=True)  # finished: metrics.json is the record now
    return metrics
