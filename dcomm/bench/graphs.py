"""``python -m dcomm.bench.graphs``: the channel layers against plain PyG layers on synthetic graphs at scale.

For each graph size (by default about 10k, 140k and 1.4M edges: 128 features, 40 classes, mean degree 14,
:func:`~dcomm.graphs.synthetic.homophilous_graph`) and each layer (GAT, GCN, SAGE), one full-batch training
epoch of four models is timed: the plain PyG layers (the baseline), and the dcomm model of ``model=<layer>``
with ``channel=real``, ``channel=discrete channel.levels=16`` (the length penalty and the rate term both on,
and the prior's update: the task's own :func:`~dcomm.tasks.cora.task.train_epoch`), the same with one dithered
message per sender (``model.dither=node``) and ``channel=none``.
Epochs run in turn, ``--rounds`` times each after a warm-up, and the median counts, so drift hits all alike.

Peak memory is measured apart, in one child process per graph and layer whose allocator hands every block
above 128 KiB back to the kernel when it is freed (glibc's default threshold, fixed with
``MALLOC_MMAP_THRESHOLD_``, so the resident size follows the live tensors): before each model the child
trims the heap and resets the kernel's peak
resident size (``/proc/self/clear_refs``), trains ``--memory-epochs`` epochs, and reads the peak
(``VmHWM``); the figure is that peak above the resident size before the model was built.

``--out DIR`` writes ``bench_graphs.csv``, a figure of epoch time against edges and ``report.md``,
stamped with the commit, date and machine.
"""

from __future__ import annotations

import argparse
import csv
import ctypes
import gc
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any, Callable

import torch
import torch.nn.functional as F
from torch import nn

LAYERS = ("gat", "gcn", "sage")
VARIANTS = ("pyg", "real", "discrete M=16", "M=16 dither=node", "none")
CHANNEL_OVERRIDES = {"real": ["channel=real"], "discrete M=16": ["channel=discrete", "channel.levels=16"],
                     "M=16 dither=node": ["channel=discrete", "channel.levels=16", "model.dither=node"],
                     "none": ["channel=none"]}
LAM = RATE = 0.1  # the discrete model's penalty and rate weights: both terms in the graph
DEGREE, CLASSES, FEATURES = 14, 40, 128
SIZES = {"10k": 10_000, "140k": 140_000, "1.4M": 1_400_000}


class PlainGNN(nn.Module):
    """The plain PyG two-layer model of ``layer`` at the dcomm model's sizes (GAT: ``heads x hidden``,
    ELU; GCN and SAGE: ``hidden``, ReLU; SAGE is PyG's mean ``SAGEConv`` without projection)."""

    def __init__(self, layer: str, cfg: Any, in_channels: int, classes: int) -> None:
        super().__init__()
        from torch_geometric.nn import GATConv, GCNConv, SAGEConv

        self.dropout = cfg.dropout
        if layer == "gat":
            self.conv1 = GATConv(in_channels, cfg.hidden, heads=cfg.heads, dropout=cfg.dropout)
            self.conv2 = GATConv(cfg.hidden * cfg.heads, classes, heads=cfg.out_heads, concat=False, dropout=cfg.dropout)
            self.act: Callable = F.elu
        else:
            conv = GCNConv if layer == "gcn" else SAGEConv
            self.conv1, self.conv2, self.act = conv(in_channels, cfg.hidden), conv(cfg.hidden, classes), F.relu

    def forward(self, x, edge_index):
        x = self.act(self.conv1(F.dropout(x, self.dropout, self.training), edge_index))
        return self.conv2(F.dropout(x, self.dropout, self.training), edge_index)


def make_graph(edges: int, seed: int = 0):
    """A synthetic graph of about ``edges`` directed edges, with a train mask on a third of its nodes."""
    from dcomm.graphs.synthetic import homophilous_graph

    nodes = max(edges // DEGREE, 2 * CLASSES)
    data = homophilous_graph(nodes, CLASSES, DEGREE, 0.8, FEATURES, 1.0, seed)
    data.train_mask = torch.rand(nodes, generator=torch.Generator().manual_seed(seed)) < 1 / 3
    return data


def build(layer: str, variant: str, data) -> tuple[nn.Module, Callable[[], None]]:
    """The model of ``variant`` and one training epoch of it (Adam, as ``dcomm`` trains)."""
    from dcomm.bench import compose_objects
    from dcomm.channels import build_channel
    from dcomm.tasks.cora.task import train_epoch

    objs = compose_objects(["task=cora", f"model={layer}", *CHANNEL_OVERRIDES.get(variant, [])])
    cfg = objs["model"]
    if variant == "pyg":
        model: nn.Module = PlainGNN(layer, cfg, data.num_features, CLASSES)
    else:
        model = cfg.build(data.num_features, CLASSES, build_channel(objs["channel"]))
    opt = torch.optim.Adam(model.parameters(), lr=0.005, weight_decay=5e-4)
    coded = objs["channel"].name == "discrete"

    def epoch() -> None:
        if variant == "pyg":
            model.train()
            opt.zero_grad()
            out = model(data.x, data.edge_index)
            F.cross_entropy(out[data.train_mask], data.y[data.train_mask]).backward()
            opt.step()
        else:
            train_epoch(model, opt, data, LAM if coded else 0.0, RATE if coded else 0.0)

    return model, epoch


def time_epochs(layer: str, data, rounds: int) -> dict[str, float]:
    """Median epoch seconds of each variant, interleaved."""
    epochs = {v: build(layer, v, data)[1] for v in VARIANTS}
    for f in epochs.values():  # warm-up
        f()
    times: dict[str, list[float]] = {v: [] for v in VARIANTS}
    for _ in range(rounds):
        for v, f in epochs.items():
            t0 = time.perf_counter()
            f()
            times[v].append(time.perf_counter() - t0)
    return {v: statistics.median(t) for v, t in times.items()}


def _rss(field: str) -> int:
    """``VmRSS`` or ``VmHWM`` of this process, bytes."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith(field + ":"):
            return int(line.split()[1]) * 1024
    raise RuntimeError(f"no {field} in /proc/self/status")


def peak_memory(layer: str, edges: int, epochs: int) -> dict[str, int]:
    """Peak resident bytes of each variant's epochs above the resident size before its model (child side)."""
    tiny = make_graph(20 * DEGREE * CLASSES)
    for v in VARIANTS:  # imports, config composition and first-use allocations, outside the measurement
        build(layer, v, tiny)[1]()
    data = make_graph(edges)
    libc = ctypes.CDLL("libc.so.6")
    out = {}
    for v in VARIANTS:
        gc.collect()
        libc.malloc_trim(0)
        base = _rss("VmRSS")
        Path("/proc/self/clear_refs").write_text("5")  # the peak starts again from here
        _, epoch = build(layer, v, data)
        for _ in range(epochs):
            epoch()
        out[v] = _rss("VmHWM") - base
        del epoch
    return out


def measure_memory(layer: str, edges: int, epochs: int) -> dict[str, int]:
    """:func:`peak_memory` in a fresh child process whose freed tensors go back to the kernel."""
    env = {**os.environ, "MALLOC_MMAP_THRESHOLD_": "131072", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    cmd = [sys.executable, "-m", "dcomm.bench.graphs", "--child", layer, str(edges), str(epochs)]
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True)
    if proc.returncode:
        raise RuntimeError(f"memory child failed:\n{proc.stderr[-2000:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def stamp() -> str:
    """One line: the commit (and whether the tree was dirty), the date, the machine and torch's version."""
    import datetime as dt
    import platform

    from dcomm.runs import git_state, machine

    git, mach = git_state(), machine()
    commit = f"`{git['commit']}`" + (" (dirty)" if git["dirty"] else "")
    when = dt.datetime.now(dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    return (f"Commit {commit}, {when}; machine: {mach['cpu']}, {mach['cores']} cores, {mach['platform']}; "
            f"python {platform.python_version()}, torch {torch.__version__}.")


def write_page(rows: list[dict[str, Any]], out: Path, argv: list[str]) -> None:
    """``bench_graphs.csv``, ``fig_time_edges.png`` and a stamped ``report.md`` under ``out``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    with open(out / "bench_graphs.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    fig, axes = plt.subplots(1, len({r["layer"] for r in rows}), figsize=(12, 3.8), squeeze=False)
    for ax, layer in zip(axes[0], dict.fromkeys(r["layer"] for r in rows)):
        for v in VARIANTS:
            pts = sorted((r["edges"], r["epoch_s"]) for r in rows if r["layer"] == layer and r["variant"] == v)
            ax.loglog(*zip(*pts), marker="o", label=v, linestyle="--" if v == "pyg" else "-")
        ax.set(title=layer.upper(), xlabel="edges", ylabel="epoch time (s)")
        ax.grid(True, which="both", alpha=0.3)
    axes[0][0].legend()
    fig.tight_layout()
    fig.savefig(out / "fig_time_edges.png", dpi=120)
    lines = ["# Channel layers against plain PyG layers at scale", "", stamp(), "",
             f"Command: `python -m dcomm.bench.graphs {' '.join(argv)}`. One full-batch training epoch on a synthetic "
             f"graph ({FEATURES} features, {CLASSES} classes, mean degree {DEGREE}), median of the timed rounds, one "
             "torch thread; ratio = against the plain PyG model of the same layer on the same graph in the same run. "
             "Peak memory: above the resident size before the model was built, in a child process per graph and layer.",
             "", "| edges | layer | model | epoch (s) | time ratio | peak memory (MiB) | memory ratio |",
             "|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['edges']:,} | {r['layer']} | {r['variant']} | {r['epoch_s']:.3f} | {r['time_ratio']:.2f}x | "
                     f"{r['peak_mib']:.0f} | {r['memory_ratio']:.2f}x |")
    lines += ["", "![epoch time against edges](fig_time_edges.png)", ""]
    (out / "report.md").write_text("\n".join(lines))


def main(argv: list[str] | None = None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["--child"]:
        print(json.dumps(peak_memory(argv[1], int(argv[2]), int(argv[3]))))
        return
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--sizes", default=",".join(SIZES), help=f"graph sizes in edges, of {', '.join(SIZES)} or integers")
    p.add_argument("--layers", default=",".join(LAYERS))
    p.add_argument("--rounds", type=int, default=5, help="timed epochs per model")
    p.add_argument("--memory-epochs", type=int, default=2)
    p.add_argument("--out", type=Path, help="write the CSV, figure and report.md here")
    args = p.parse_args(argv)
    from dcomm.memory import describe, keep_freed_memory

    torch.set_num_threads(1)
    keep_freed_memory()
    print(describe(), flush=True)
    layers = [x for x in args.layers.split(",") if x]
    if bad := [x for x in layers if x not in LAYERS]:
        p.error(f"unknown layer {bad[0]!r}; choose from {', '.join(LAYERS)}")
    rows = []
    for size in [s for s in args.sizes.split(",") if s]:
        edges = SIZES.get(size) or int(float(size))
        data = make_graph(edges)
        print(f"graph: {data.num_nodes:,} nodes, {data.num_edges:,} edges", flush=True)
        for layer in layers:
            med = time_epochs(layer, data, args.rounds)
            mem = measure_memory(layer, edges, args.memory_epochs)
            for v in VARIANTS:
                rows.append(dict(edges=data.num_edges, layer=layer, variant=v, epoch_s=med[v],
                                 time_ratio=med[v] / med["pyg"], peak_mib=mem[v] / 2**20,
                                 memory_ratio=mem[v] / max(mem["pyg"], 1)))
                r = rows[-1]
                print(f"  {layer:4s} {v:14s} {r['epoch_s']:8.3f} s {r['time_ratio']:5.2f}x   "
                      f"{r['peak_mib']:8.0f} MiB {r['memory_ratio']:5.2f}x", flush=True)
    if args.out:
        write_page(rows, args.out, argv)
        print(f"wrote {args.out}/report.md")


if __name__ == "__main__":
    main()
