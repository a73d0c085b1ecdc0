"""The relay task's report page (``RelayTask.report``): a table of accuracy and bits per message by arm, and a
figure of accuracy against payload bits per message. It uses only dcomm's generic report parts."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Callable, Optional, Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from dcomm.report.arms import Arm  # noqa: E402
from dcomm.report.figures import DPI, Figure, label_n, palette  # noqa: E402
from dcomm.report.sections import Context  # noqa: E402
from dcomm.report.tables import Table, arm_row, config_columns, fmt_summary, summaries  # noqa: E402

METRICS = ("accuracy", "payload_bits_per_message", "framed_bits_per_message")  # metrics.json keys


#: metrics of runs written before docs/bits.md: earlier name -> name now
LEGACY = {"wire_bits_per_message": "framed_bits_per_message"}


def relay_table(arms: Sequence[Arm]) -> Optional[Table]:
    """Accuracy, payload and wire bits per message: mean and 95% t interval over each arm's seeds."""
    mine = [a for a in arms if a.finished]
    if not mine:
        return None
    keys = config_columns(mine)
    rows = [{**arm_row(a, keys), **summaries(a, METRICS)} for a in mine]
    md: list[tuple[str, Callable[[dict[str, Any]], str]]] = [
        ("arm", lambda r: r["arm"]), ("n", lambda r: str(r["n"])),
        ("accuracy", lambda r: fmt_summary(r["_accuracy"], 3)),
        ("payload bits/msg", lambda r: fmt_summary(r["_payload_bits_per_message"], 2)),
        ("wire bits/msg", lambda r: fmt_summary(r["_framed_bits_per_message"], 2))]
    caption = ("Final evaluation on every item once (a fixed noise draw): accuracy of the receiver's guess, the "
               "channel's payload bits per message and its framed wire bits per message; mean ± 95% Student-t CI "
               "over the finished seeds (n).")
    return Table("relay_accuracy_bits", "relay: accuracy and bits per message", caption, rows, md)


def fig_accuracy_bits(arms: Sequence[Arm], out: Path, styles: Optional[dict] = None) -> Optional[Figure]:
    """Accuracy against payload bits per message: one point per arm (its mean), 95% intervals both ways."""
    mine = [a for a in arms if a.summary("accuracy").n and a.summary("payload_bits_per_message").n]
    if not mine:
        return None
    styles = styles or palette(mine)
    fig, ax = plt.subplots(figsize=(6.4, 4.6))
    for a in mine:
        sx, sy, st = a.summary("payload_bits_per_message"), a.summary("accuracy"), styles[a.key]
        ax.errorbar([sx.mean], [sy.mean], xerr=[0.0 if sx.n < 2 else sx.ci], yerr=[0.0 if sy.n < 2 else sy.ci],
                    marker=st.marker, color=st.color, capsize=3, ls="", label=label_n(a))
    ax.set_xlabel("payload bits per message")
    ax.set_ylabel("accuracy")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, frameon=False)
    ax.set_title("relay: accuracy against payload bits per message", fontsize=10)
    fig.tight_layout()
    path = out / "relay_accuracy_vs_bits.png"
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return Figure(path, "relay: accuracy against payload bits",
                  "Each arm's mean accuracy against its mean payload bits per message, with 95% Student-t "
                  "intervals over seeds both ways (none with one seed).")


def sections(arms: list[Arm], ctx: Context) -> tuple[list[Table], list[Figure]]:
    """The relay table and figure."""
    t, f = relay_table(arms), fig_accuracy_bits(arms, ctx.out, ctx.styles)
    return ([t] if t is not None else []), ([f] if f is not None else [])


__all__ = ["METRICS", "fig_accuracy_bits", "relay_table", "sections"]
