"""The report's generic figure parts (matplotlib, Agg): the figure record, one style per arm, curve bands,
the legend under the panels, a plain-number log axis, and any task's train.csv curves. Every channel has its
own hue in every figure; the series of one channel are shades of it (and differ in line style and marker).
A task's own figures live in its report module (:mod:`dcomm.report.sections`)."""

from __future__ import annotations

import colorsys
import logging
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Optional, Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.colors import to_rgb  # noqa: E402
from matplotlib.ticker import FuncFormatter, LogLocator, MaxNLocator, NullFormatter  # noqa: E402
import numpy as np  # noqa: E402

from dcomm.report.arms import Arm, of_task, series_key  # noqa: E402
from dcomm.report.stats import Band, band  # noqa: E402
from dcomm.report.tables import is_timing  # noqa: E402

log = logging.getLogger(__name__)
DPI = 150
MIN_BAND = 3  # with 2 runs the t interval is 12.7 standard errors wide: drawn, it hides every curve
RAGGED_NOTE = ("Mean over the runs still going at each point (runs stop at different epochs under early "
               "stopping); the line thins once any run of the arm has stopped. The band is the 95% Student-t CI "
               f"over the runs still going, drawn only where at least {MIN_BAND} remain.")


@dataclass
class Figure:
    path: Path
    title: str
    caption: str


def _steps_label(v: float, _pos=None) -> str:
    return f"{v / 1e6:g}M" if abs(v) >= 1e6 else (f"{v / 1e3:g}k" if abs(v) >= 1e3 else f"{v:g}")


# A hue per channel name, far apart; channels the report does not know take the next free one.
CHANNEL_COLORS = {"real": "#1f77b4", "discrete": "#d62728", "bernoulli": "#2ca02c", "gumbel": "#8e24aa",
                  "none": "#7f7f7f"}
EXTRA_COLORS = ("#ff7f0e", "#bcbd22", "#e377c2", "#00c2c7", "#8c564b")  # orange, olive, pink, cyan, brown
LIGHTNESS = (0.28, 0.66)  # the shades of one hue: darkest (first series) to lightest
LINESTYLES = ("-", "--", "-.", ":")
MARKERS = ("o", "s", "^", "D", "v", "P")


@dataclass(frozen=True)
class Style:
    """How one arm is drawn."""

    color: tuple[float, float, float]
    linestyle: str
    marker: str


def channel_colors(channels: Sequence[str]) -> dict[str, tuple[float, float, float]]:
    """Base colour of each channel name: the fixed ones, then :data:`EXTRA_COLORS`, then hues spread
    by the golden angle."""
    out = {c: to_rgb(CHANNEL_COLORS[c]) for c in channels if c in CHANNEL_COLORS}
    extra = [c for c in dict.fromkeys(channels) if c not in CHANNEL_COLORS]
    for i, c in enumerate(extra):
        if i < len(EXTRA_COLORS):
            out[c] = to_rgb(EXTRA_COLORS[i])
        else:
            out[c] = colorsys.hls_to_rgb((0.11 + 0.618034 * i) % 1.0, 0.45, 0.7)
    return out


def shade(rgb: tuple[float, float, float], i: int, n: int) -> tuple[float, float, float]:
    """The ``i``-th of ``n`` shades of one hue (same hue and saturation, lightness dark to light)."""
    if n <= 1:
        return tuple(rgb)
    h, _, s = colorsys.rgb_to_hls(*rgb)
    lo, hi = LIGHTNESS
    return colorsys.hls_to_rgb(h, lo + (hi - lo) * i / (n - 1), s)


def palette(arms: Sequence[Arm]) -> dict[str, Style]:
    """One style per arm, the same in every figure of a report: the channel's hue, a shade (and
    marker) per series of that channel (the arms of one λ curve share it), a line style per arm."""
    base = channel_colors([a.channel or "?" for a in arms])
    out: dict[str, Style] = {}
    for ch, rgb in base.items():
        mine = [a for a in arms if (a.channel or "?") == ch]
        series = list(dict.fromkeys(series_key(a) for a in mine))
        seen: dict[str, int] = {}
        for a in mine:
            i = series.index(series_key(a))
            j = seen[series_key(a)] = seen.get(series_key(a), -1) + 1
            out[a.key] = Style(shade(rgb, i, len(series)), LINESTYLES[(i + j) % len(LINESTYLES)],
                               MARKERS[i % len(MARKERS)])
    return out


def _styles(arms: Sequence[Arm], styles: Optional[dict]) -> list[Style]:
    styles = styles or palette(arms)
    return [styles[a.key] for a in arms]


def _draw(ax, b: Band, full: int, color, label: str, ls: str = "-") -> None:
    """Mean line (thick while all ``full`` runs go on, thin once one has ended) and the CI band."""
    fin = np.isfinite(b.mean)
    if not fin.any():
        return
    x, y, whole = b.x[fin], b.mean[fin], (b.alive >= full)[fin]
    k = int(whole.sum())  # runs end, they do not restart: the thick part is a prefix
    if k:
        ax.plot(x[:k], y[:k], color=color, lw=1.6, ls=ls, label=label)
    if k < len(x):
        ax.plot(x[max(k - 1, 0):], y[max(k - 1, 0):], color=color, lw=0.9, ls=ls, alpha=0.7,
                label=None if k else label)
    ok = np.isfinite(b.lo) & (b.n >= MIN_BAND)
    if ok.any():
        ax.fill_between(b.x, b.lo, b.hi, where=ok, color=color, alpha=0.18, lw=0)


def label_n(arm: Arm) -> str:
    """The arm's label and its seed count, for a legend."""
    n, u = len(arm.finished), len(arm.unfinished)
    return f"{arm.label} (n={n}{f'+{u} unfinished' if u else ''})"


def legend_below(fig, axes: Sequence, max_cols: int, fontsize: float = 8) -> None:
    """One legend of the ``axes``' labelled artists under the panels, then the layout: as many columns
    (up to ``max_cols``) as the figure's width holds, and the figure made taller by the legend's
    height, so that long labels are neither cut at the sides nor drawn over the panels."""
    handles: dict = {}
    for ax in axes:
        for h, lab in zip(*ax.get_legend_handles_labels()):
            handles.setdefault(lab, h)
    if not handles:
        fig.tight_layout()
        return
    renderer = fig.canvas.get_renderer()
    room = 0.98 * fig.get_figwidth() * fig.dpi
    for ncol in range(max(1, min(max_cols, len(handles))), 0, -1):
        legend = fig.legend(list(handles.values()), list(handles), loc="lower center", ncol=ncol,
                            fontsize=fontsize, frameon=False)
        box = legend.get_window_extent(renderer)
        if box.width <= room or ncol == 1:
            break
        legend.remove()
    width, height = fig.get_size_inches()
    extra = box.height / fig.dpi + 0.1
    fig.set_size_inches(width, height + extra)
    fig.tight_layout(rect=(0, extra / (height + extra), 1, 1))


def curves(arms: Sequence[Arm], x: str, panels: Sequence[tuple[str, str]], path: Path, title: str,
           xlabel: str, styles: Optional[dict] = None, ncols: int = 3) -> Optional[Path]:
    """One panel per ``(column, ylabel)`` of train.csv against ``x`` (``ncols`` to a row), one band per arm."""
    arms = [a for a in arms if any(a.series(col, x) for col, _ in panels)]
    if not arms:
        return None
    ncols = min(ncols, len(panels))
    nrows = math.ceil(len(panels) / ncols)
    width = 6.2 if ncols <= 2 else 5.0
    fig, grid = plt.subplots(nrows, ncols, figsize=(width * ncols, 3.9 * nrows + 0.5), squeeze=False)
    axes = list(grid.flat)
    for ax in axes[len(panels):]:
        ax.set_visible(False)
    for ax, (col, ylabel) in zip(axes, panels):
        for arm, style in zip(arms, _styles(arms, styles)):
            series = arm.series(col, x)
            if series:
                _draw(ax, band(series), len(series), style.color, label_n(arm), style.linestyle)
        ax.set_xlabel(xlabel)
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
        if x == "env_steps":
            ax.xaxis.set_major_formatter(FuncFormatter(_steps_label))
    fig.suptitle(title, fontsize=11)
    legend_below(fig, axes[:len(panels)], 5 if len(arms) <= 5 else 4)
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


MAX_PANELS = 12


def fig_curves(task: str, arms: Sequence[Arm], out: Path, styles: Optional[dict] = None) -> Optional[Figure]:
    """Any task: every numeric train.csv column (timings aside) against the file's first column."""
    mine = of_task(arms, task)
    x, cols = None, {}
    for a in mine:
        for r in a.runs:
            if not r.curve:
                continue
            names = list(r.curve)
            x = x or names[0]
            if names[0] != x:
                continue
            for c in names[1:]:
                if not is_timing(c) and np.isfinite(r.curve[c]).any():
                    cols[c] = None
    if x is None or not cols:
        return None
    shown = list(cols)[:MAX_PANELS]
    name = "".join(c if c.isalnum() or c in "-_" else "_" for c in task)
    path = curves(mine, x, [(c, c) for c in shown], out / f"{name}_curves.png", f"{task}: train.csv by {x}", x,
                  styles)
    if path is None:
        return None
    caption = (f"Each numeric column of train.csv against its first column ({x}), one band per arm. {RAGGED_NOTE}")
    if len(cols) > len(shown):
        caption += f" Not drawn ({len(cols) - len(shown)} more columns): {', '.join(list(cols)[len(shown):])}."
    return Figure(path, f"{task}: training curves", caption)


def bits_text(v: float) -> str:
    """A bit count as a label: whole numbers from 100 up, else 3 significant digits."""
    return f"{v:.0f}" if v >= 100 else f"{v:.3g}"


def log_x(ax) -> None:
    """Log x with plain-number labels, as many as the range has room for (call after plotting)."""
    ax.set_xscale("log")
    lo, hi = ax.get_xlim()
    decades = math.log10(hi / lo) if lo > 0 and hi > lo else 3.0
    if decades < 0.5:  # a narrow range: evenly spaced plain ticks read better than sparse log ones
        ax.xaxis.set_major_locator(MaxNLocator(5))
    else:
        subs = (1.0, 1.5, 2.0, 3.0, 5.0, 7.0) if decades < 1.2 else ((1.0, 2.0, 5.0) if decades < 3.5 else (1.0,))
        ax.xaxis.set_major_locator(LogLocator(base=10, subs=subs))
    ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    ax.xaxis.set_minor_formatter(NullFormatter())
