"""The report's figures of accuracy against bits for Cora: thesis Fig. 6 (accuracy against bits per edge,
one curve per M across λ, with the thesis's points and any Optuna Pareto front) and Fig. 7 (one panel per
bits accounting). Styles, the figure record and the log axis come from :mod:`dcomm.report.figures`."""

from __future__ import annotations

from pathlib import Path
from typing import Optional, Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from dcomm import reference  # noqa: E402
from dcomm.report.arms import Arm, series_key  # noqa: E402
from dcomm.report.collect import Sweep  # noqa: E402
from dcomm.report.figures import DPI, MIN_BAND, Figure, bits_text, label_n, legend_below, log_x, palette  # noqa: E402
from dcomm.report.stats import pareto_mask  # noqa: E402
from dcomm.report.tables import framed_note  # noqa: E402
from dcomm.tasks.cora.report_tables import BASELINES, THESIS2_CHANNEL, THESIS_HIDDEN, graph_name  # noqa: E402


def pareto_fronts(sweeps: Sequence[Sweep]) -> tuple[list[tuple[str, str, np.ndarray, str]], list[str]]:
    """Pareto fronts of the Optuna sweeps: (x key, y key, points (n, 2), source); notes on those skipped."""
    fronts, notes = [], []
    for s in sweeps:
        if s.sweeper != "optuna":
            continue
        obj, dirs = s.objectives, s.directions
        if not obj or len(obj) != 2 or len(dirs) != 2:
            notes.append(f"{s.path.name}: Optuna objectives {obj} / directions {dirs} are not (accuracy, bits); "
                         "no Pareto front drawn")
            continue
        xi = next((i for i, o in enumerate(obj) if "bits" in o), None)
        yi = next((i for i, o in enumerate(obj) if "acc" in o), None)
        if xi is None or yi is None or xi == yi:
            notes.append(f"{s.path.name}: objectives {obj} are not one accuracy and one bits key; "
                         "no Pareto front drawn")
            continue
        if s.results and isinstance(s.results.get("solutions"), list):
            pts = np.array([[float(sol["values"][xi]), float(sol["values"][yi])] for sol in s.results["solutions"]])
            source = "optimization_results.yaml"
        else:
            done = [r for r in s.runs if r.status == "finished" and all(o in r.metrics for o in obj)]
            if not done:
                continue
            raw = np.array([[float(r.metrics[obj[xi]]), float(r.metrics[obj[yi]])] for r in done])
            pts = raw[pareto_mask(raw, [dirs[xi] == "maximize", dirs[yi] == "maximize"])]
            source = f"computed from {len(done)} finished trials (no optimization_results.yaml)"
        fronts.append((obj[xi], obj[yi], pts[np.argsort(pts[:, 0])], source))
    return fronts, notes


def fig6(arms: Sequence[Arm], sweeps: Sequence[Sweep], out: Path, with_thesis: bool,
         styles: Optional[dict] = None) -> Optional[Figure]:
    """Thesis Fig. 6: accuracy against bits per edge (log x), one curve per M across λ, real as points."""
    fronts, notes = pareto_fronts(sweeps)
    xkey = fronts[0][0] if fronts else "expected_bits_per_edge"
    cora = [a for a in arms if a.task == "cora" and a.summary(xkey).n]
    if not any(a.channel not in BASELINES for a in cora):
        return None
    series: dict[str, list[Arm]] = {}
    for a in cora:
        if a.channel not in BASELINES:
            series.setdefault(series_key(a), []).append(a)
    reals = [a for a in cora if a.channel in BASELINES]
    styles = styles or palette(cora)
    fig, axes = plt.subplots(1, 3 if with_thesis else 2, figsize=(16.5 if with_thesis else 12, 4.8), squeeze=False)
    axes = list(axes[0])
    axes[1].sharex(axes[0])
    for ax, ykey, ylabel in ((axes[0], "val_acc", "validation accuracy"), (axes[1], "test_acc", "test accuracy")):
        for members in series.values():
            members = sorted(members, key=lambda a: a.lam or 0.0)
            st = styles[members[0].key]
            xs, ys = [a.summary(xkey) for a in members], [a.summary(ykey) for a in members]
            name = members[0].series_label
            ns = sorted({s.n for s in ys})
            ax.plot([s.mean for s in xs], [s.mean for s in ys], color=st.color, lw=1.1, ls=st.linestyle,
                    marker=st.marker, ms=0,
                    label=f"{name} (n={'-'.join(map(str, (ns[0], ns[-1]) if len(ns) > 1 else ns))} per point)")
            for rank, (a, sx, sy) in enumerate(zip(members, xs, ys)):
                size = 3.5 + 5.5 * rank / (len(members) - 1) if len(members) > 1 else 7.0
                _point(ax, a, xkey, ykey, sx, sy, st.color, st.marker, size)
                if ax is axes[0] and len(members) > 1 and rank in (0, len(members) - 1) and a.lam is not None:
                    ax.annotate(f"λ={a.lam:g}", (sx.mean, sy.mean), textcoords="offset points",
                                xytext=(5, 4 if rank else -9), fontsize=7, color=st.color)
        for a in reals:
            color = styles[a.key].color
            sx, sy = a.summary(xkey), a.summary(ykey)
            _point(ax, a, xkey, ykey, sx, sy, color, "*", 12)
            ax.plot([], [], "*", color=color, ms=10, label=f"{a.label}, 32-bit (n={sy.n})")
        for fx, fy, pts, source in fronts:
            if fy == ykey:
                ax.step(pts[:, 0], pts[:, 1], where="post", color="k", lw=1.0, ls="--")
                ax.plot(pts[:, 0], pts[:, 1], "kD", ms=4, label=f"Optuna Pareto front ({source.split(' (')[0]})")
        ax.margins(x=0.08)  # room for the λ labels at the ends
        log_x(ax)
        ax.set_xlabel(f"{xkey.replace('_', ' ')} (log scale)")
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3, which="both")
    axes[0].set_title("validation accuracy (the thesis's measure)", fontsize=10)
    axes[1].set_title("test accuracy", fontsize=10)
    if with_thesis:
        thesis_m: dict = {}  # the thesis's M curves (8 features per head) in the colour of ours
        for m in series.values():
            a = min(m, key=lambda a: a.lam or 0.0)
            if a.channel == THESIS2_CHANNEL and a.get("model.hidden", THESIS_HIDDEN) == THESIS_HIDDEN:
                thesis_m.setdefault(a.get("channel.levels"), styles[a.key].color)
        _thesis_points(axes[2], list(thesis_m), list(thesis_m.values()))
        log_x(axes[2])
        axes[2].set_xlabel("thesis bits per edge (its own accounting, log scale)")
        axes[2].set_ylabel("validation accuracy")
        axes[2].set_title("thesis Table 3 (for comparison)", fontsize=10)
        axes[2].grid(alpha=0.3, which="both")
    fig.suptitle(f"{graph_name(cora)}: accuracy against bits per edge", fontsize=11)
    legend_below(fig, axes, 3)
    path = out / "fig6_acc_vs_bits.png"
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    caption = (f"Accuracy (y) against {xkey} (x, log scale): one curve per M through the means of its λ values, "
               "in λ order (marker size grows with λ; the smallest and largest λ are labelled on the left panel), "
               "the real-valued 32-bit baselines as stars. Faint dots: the single seeds. Error bars: 95% "
               f"Student-t CI over seeds, drawn where an arm has at least {MIN_BAND} finished seeds.")
    if with_thesis:
        caption += (" Right panel: the thesis's Table 3 (validation accuracy against its own bits accounting, in "
                    "which the real 8-per-head baseline costs 3840 bits), for the M values present here.")
    for fx, fy, pts, source in fronts:
        caption += f" Black diamonds/dashed steps: Optuna Pareto front ({fy} vs {fx}), {source}."
    if notes:
        caption += " " + " ".join(notes)
    return Figure(path, "Fig. 6: accuracy against bits per edge", caption)


# the accountings of fig_accounting, in panel order: (metrics.json key, panel title)
ACCOUNTINGS = (("payload_bits_per_edge", "payload (thesis)"), ("framed_bits_per_edge", "framed (the channel's stream)"),
               ("huffman_bits_per_edge", "whole-message Huffman"), ("entropy_bits_per_edge", "entropy-coded"))
REAL_BITS = "framed_bits_per_edge"  # where the real-valued baselines sit in every panel (32 bits a value)
REAL_MARGIN = 0.01  # the accuracy line: the best real arm's mean test accuracy less one point


FAINT = 0.25  # the alpha of the arms off the accuracy-against-bits frontier


def frontier(points: Sequence[tuple[Arm, float, float]]) -> list[tuple[Arm, float, float]]:
    """The ``(arm, bits, accuracy)`` points no other point beats (fewer or as many bits and at least as
    accurate, one of them strictly), by bits."""
    if not points:
        return []
    mask = pareto_mask(np.array([[x, y] for _, x, y in points]), [False, True])
    return sorted((p for p, keep in zip(points, mask) if keep), key=lambda p: (p[1], -p[2]))


def fig_accounting(arms: Sequence[Arm], out: Path, styles: Optional[dict] = None) -> Optional[Figure]:
    """Test accuracy against bits per edge (log x), a panel per accounting; None without entropy-coded runs."""
    cora = [a for a in arms if a.task == "cora" and a.summary("test_acc").n]
    if not any(a.summary("entropy_bits_per_edge").n for a in cora):
        return None
    styles = styles or palette(cora)
    reals = [a for a in cora if a.channel in BASELINES and a.summary(REAL_BITS).n]
    coded = [a for a in cora if a.channel not in BASELINES]
    line = max(a.summary("test_acc").mean for a in reals) - REAL_MARGIN if reals else None
    fig, grid = plt.subplots(1, len(ACCOUNTINGS), figsize=(4.6 * len(ACCOUNTINGS), 4.8), sharex=True, sharey=True,
                             squeeze=False)
    axes = list(grid[0])
    for ax, (key, name) in zip(axes, ACCOUNTINGS):
        drawn = []  # (arm, bits, accuracy) of each point in the panel
        for a, xkey in [(a, key) for a in coded] + [(a, REAL_BITS) for a in reals]:
            sx, sy = a.summary(xkey), a.summary("test_acc")
            if sx.n and sx.mean > 0:  # else no such accounting, or nothing a log axis can show
                drawn.append((a, sx.mean, sy.mean))
        front = frontier(drawn)
        on = {id(d[0]) for d in front}
        for a, x, y in drawn:
            xkey = REAL_BITS if a.channel in BASELINES else key
            st, real = styles[a.key], a.channel in BASELINES
            marker, ms = ("*", 12) if real else (st.marker, 6.5)
            if id(a) not in on:  # off the frontier: faint and unnamed
                ax.plot([x], [y], marker, color=st.color, ms=ms * 0.8, alpha=FAINT, mew=0)
                continue
            _point(ax, a, xkey, "test_acc", a.summary(xkey), a.summary("test_acc"), st.color, marker, ms)
            ax.plot([], [], marker, color=st.color, ms=10 if real else 6,
                    label=f"{label_n(a)}{', 32-bit' if real else ''}")
        if len(front) > 1:
            ax.step([d[1] for d in front], [d[2] for d in front], where="post", color="0.45", lw=0.8, ls="--",
                    zorder=1)
        ringed = None
        if line is not None:
            ax.axhline(line, color="0.25", ls=":", lw=1.1, label="real − 1 point")
            ok = [d for d in drawn if d[2] >= line - 1e-9]  # a mean on the line counts (float rounding)
            if ok:
                ringed, x, y = min(ok, key=lambda d: d[1])
                ax.plot([x], [y], "o", ms=14, mfc="none", mec="k", mew=1.0)
                ax.annotate(f"{ringed.label}\n{bits_text(x)} bits", (x, y), textcoords="offset points",
                            xytext=(9, -22), fontsize=7, arrowprops={"arrowstyle": "-", "color": "0.3", "lw": 0.6})
        for i, (a, x, y) in enumerate(front):  # above and below in turn: neighbours on the frontier stay apart
            if a is not ringed:
                ax.annotate(a.label, (x, y), textcoords="offset points", xytext=(5, 5 if i % 2 else -10),
                            fontsize=6.5, color=styles[a.key].color)
        ax.set_title(name, fontsize=10)
        ax.margins(x=0.12)  # room for the label
        ax.set_xlabel("bits per edge (log scale)")
        ax.grid(alpha=0.3, which="both")
    axes[0].set_ylabel("test accuracy")
    for ax in axes:
        log_x(ax)
    fig.suptitle(f"{graph_name(cora)}: test accuracy against bits per edge, by accounting", fontsize=11)
    legend_below(fig, axes, 4)
    path = out / "fig7_acc_vs_accounting.png"
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    caption = ("Test accuracy (y) against bits per edge (x, log scale, the same in every panel), one panel per "
               "accounting of the same messages. Payload: the thesis's code length, which is not uniquely "
               "decodable. Framed: each channel's own stream of each layer, header included. Whole-message "
               "Huffman: each layer's messages as codewords of a code agreed in advance (fitted on the other half "
               "of the edges under another noise draw). Entropy-coded: one ANS stream per layer under the prior "
               "as training left it, 23-byte header included, decoded and checked; the priors' own bits are "
               "the tables' `prior_bits`, not counted per edge. An arm appears in a panel where its runs report "
               "that accounting; the real-valued baselines (stars) sit at their framed bits (32 bits a value) in "
               "every panel, for reference. In each panel the arms on the accuracy-against-bits frontier (no other arm "
               "is as accurate for as few bits; dashed steps) are named and drawn in full, with their single seeds "
               "as faint dots and 95% Student-t CI bars where an arm has at least "
               f"{MIN_BAND} finished seeds; the other arms are faint unnamed markers (every arm's numbers: the "
               "tables).")
    if line is not None:
        caption += (f" Dotted line: the best real arm's mean test accuracy less {REAL_MARGIN:g} "
                    "(\"real − 1 point\"); the ringed, labelled arm in each panel is the one with the fewest mean "
                    "bits per edge among those at or above it.")
    caption += framed_note(list(arms))
    return Figure(path, "Fig. 7: accuracy against bits per edge, by accounting", caption)


def _point(ax, arm: Arm, xkey: str, ykey: str, sx, sy, color, marker: str, ms: float) -> None:
    """One arm: its seeds as faint dots, its mean as a marker, CI bars when it has enough seeds."""
    seeds = [(x, y) for x, y in zip(arm.values(xkey), arm.values(ykey)) if x is not None and y is not None]
    if seeds:
        ax.plot(*zip(*seeds), ".", color=color, alpha=0.35, ms=4)
    if sx.n >= MIN_BAND:
        lo = min(sx.ci, 0.95 * sx.mean)  # a log axis has no room below zero
        ax.errorbar([sx.mean], [sy.mean], xerr=[[lo], [sx.ci]], yerr=[[sy.ci], [sy.ci]], color=color, lw=0,
                    elinewidth=1.0, capsize=2)
    ax.plot([sx.mean], [sy.mean], marker, color=color, ms=ms, mec="white" if marker != "*" else color, mew=0.5)


def _thesis_points(ax, levels: Sequence, colors: Sequence) -> None:
    rows = reference.load("table3")
    for m, color in zip(levels, colors):
        pts = [(float(r["bits_per_edge"]), float(r["val_accuracy"]), r["lambda"]) for r in rows
               if r["channel"] == THESIS2_CHANNEL and r["levels"] == str(m)]
        if pts:
            xs, ys, lams = zip(*pts)
            ax.plot(xs, ys, ls=":", color=color, marker="o", mfc="none", ms=4, lw=1.0, label=f"thesis M={m}")
            for i in (0, len(pts) - 1):
                ax.annotate(f"λ={lams[i]}", (xs[i], ys[i]), textcoords="offset points", xytext=(5, 4 if i else -9),
                            fontsize=7, color=color)
    for r in rows:
        if r["channel"] == "real":
            ax.plot([float(r["bits_per_edge"])], [float(r["val_accuracy"])], "*", color="0.4", mfc="none", ms=10,
                    label="thesis real (8 and 1 per head)")
            ax.annotate(f"{r['message_length']}/head", (float(r["bits_per_edge"]), float(r["val_accuracy"])),
                        textcoords="offset points", xytext=(-8, -12), fontsize=7, color="0.4")
