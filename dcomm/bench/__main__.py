"""``python -m dcomm.bench``: channel GAT vs plain GATConv on Cora, and channel cost."""

from __future__ import annotations

import argparse
import statistics
import time
from typing import Callable

import torch
import torch.nn.functional as F
from torch import nn
from torch_geometric.nn import GATConv

from dcomm.bench import compose_objects
from dcomm.channels import DiscreteChannel, GumbelChannel, RealChannel
from dcomm.data import load_planetoid
from dcomm.gnn.config import GATConfig
from dcomm.gnn.model import ChannelGAT
from dcomm.memory import describe, keep_freed_memory


class PlainGAT(nn.Module):
    """PyG's GAT example: the baseline."""

    def __init__(self, in_channels: int, classes: int, hidden: int = 8, heads: int = 8) -> None:
        super().__init__()
        self.conv1 = GATConv(in_channels, hidden, heads=heads, dropout=0.6)
        self.conv2 = GATConv(hidden * heads, classes, heads=1, concat=False, dropout=0.6)

    def forward(self, x, edge_index):
        x = F.elu(self.conv1(F.dropout(x, 0.6, self.training), edge_index))
        return self.conv2(F.dropout(x, 0.6, self.training), edge_index)


def _epoch_timer(model: nn.Module, data, lam: float) -> Callable[[], float]:
    opt = torch.optim.Adam(model.parameters(), lr=0.005, weight_decay=5e-4)

    def epoch() -> float:
        t0 = time.perf_counter()
        model.train()
        opt.zero_grad()
        out = model(data.x, data.edge_index)
        loss = F.cross_entropy(out[data.train_mask], data.y[data.train_mask])
        if lam and hasattr(model, "penalty"):
            loss = loss + lam * model.penalty()
        loss.backward()
        opt.step()
        return time.perf_counter() - t0

    return epoch


def _median_interleaved(fns: dict[str, Callable[[], float]], rounds: int) -> dict[str, float]:
    """Run the timed functions in turn, ``rounds`` times each, so drift hits all equally."""
    times: dict[str, list[float]] = {k: [] for k in fns}
    for f in fns.values():  # warm-up
        for _ in range(3):
            f()
    for _ in range(rounds):
        for k, f in fns.items():
            times[k].append(f())
    return {k: statistics.median(v) for k, v in times.items()}


def gat_defaults() -> GATConfig:
    """The model of ``dcomm`` with no overrides (``conf/model/gat.yaml``: defaults live once, in YAML)."""
    return compose_objects(["task=cora"])["model"]


def bench_gat(rounds: int, root: str = "outputs/data") -> None:
    data = load_planetoid("Cora", root)[0]
    cfg = gat_defaults()
    torch.manual_seed(0)
    fns = {
        "GATConv (baseline)": _epoch_timer(PlainGAT(data.num_features, 7), data, 0.0),
        "ChannelGAT real": _epoch_timer(ChannelGAT(data.num_features, 7, RealChannel(), cfg), data, 0.0),
        "ChannelGAT discrete M=16": _epoch_timer(ChannelGAT(data.num_features, 7, DiscreteChannel(16), cfg), data, 1.0),
    }
    med = _median_interleaved(fns, rounds)
    base = med["GATConv (baseline)"]
    print(f"Cora training epoch, median of {rounds} (threads={torch.get_num_threads()}):")
    for k, v in med.items():
        print(f"  {k:28s} {1e3 * v:8.2f} ms   {v / base:5.2f}x")


def bench_channels(rounds: int, n: int = 1_000_000) -> None:
    z = torch.rand(n, requires_grad=True)
    g = torch.randn(n * 16, requires_grad=True)

    def timed(channel, u) -> Callable[[], float]:
        def run() -> float:
            t0 = time.perf_counter()
            channel(u).value.sum().backward()
            u.grad = None
            return time.perf_counter() - t0
        return run

    def baseline() -> float:  # the cheapest differentiable op on the same elements
        t0 = time.perf_counter()
        torch.sigmoid(z).sum().backward()
        z.grad = None
        return time.perf_counter() - t0

    fns = {"sigmoid (baseline)": baseline, "real": timed(RealChannel(), z),
           "discrete M=16": timed(DiscreteChannel(16), z), "gumbel M=16": timed(GumbelChannel(16), g)}
    med = _median_interleaved(fns, rounds)
    base = med["sigmoid (baseline)"]
    print(f"Channel forward+backward per million elements ({n:,} timed), median of {rounds}:")
    for k, v in med.items():
        print(f"  {k:28s} {1e9 * v / n:8.2f} ms   {v / base:5.2f}x")


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--rounds", type=int, default=30)
    p.add_argument("--elements", type=int, default=1_000_000, help="channel elements per timing")
    p.add_argument("--data-root", default="outputs/data", help="writable data root (as data.root)")
    args = p.parse_args(argv)
    keep_freed_memory()  # as dcomm runs do
    print(describe())
    bench_gat(args.rounds, args.data_root)
    bench_channels(max(5, args.rounds // 3), args.elements)


if __name__ == "__main__":
    main()
