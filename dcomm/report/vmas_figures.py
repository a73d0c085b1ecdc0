"""The VMAS page's trade-off figure: final team return against wire bits per message, a panel per env and
training budget, drawn from the rows of :func:`dcomm.report.tables.vmas_table` (the same medians, ratios
and target)."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Optional

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from dcomm.report.bits_figures import _bits_text, _log_x  # noqa: E402
from dcomm.report.figures import DPI, Figure, _label_n, palette  # noqa: E402
from dcomm.report.tables import VMAS_MIN_SEEDS, VMAS_RECIPE, VMAS_TARGET, Table, cheapest_reaching  # noqa: E402

WIRE = "eval_wire_bits_per_message"
Row = dict[str, Any]


def panels(table: Table) -> list[tuple[str, list[Row]]]:
    """The table's rows by recipe (env and training budget), for recipes with a real arm: (title, rows)."""
    by: dict[tuple, list[Row]] = {}
    for r in table.rows:
        by.setdefault(r["_recipe"], []).append(r)
    shown = [k for k in VMAS_RECIPE if k != "train.algo" and any(k in r["_arm"].flat for r in table.rows)]
    out = []
    for rows in by.values():
        if rows[0]["_real_median"] is not None:  # one recipe, one real median: the table's
            a = rows[0]["_arm"]
            parts = [str(a.get("env.scenario"))]
            parts += [f"{k.split('.')[-1]}={a.get(k) if k in a.flat else '–'}" for k in shown]
            out.append((", ".join(parts), rows))
    return out


def target_line(rows: list[Row]) -> float:
    """The return at ``VMAS_TARGET`` of the real median the table measured these rows against (negative
    returns: real / target)."""
    real = rows[0]["_real_median"]
    return real / VMAS_TARGET if real < 0 else real * VMAS_TARGET


def _seeds(row: Row) -> list[tuple[float, float]]:
    return [(float(r.metrics[WIRE]), float(r.metrics["eval_return"])) for r in row["_arm"].finished
            if r.metrics.get(WIRE) is not None and r.metrics.get("eval_return") is not None]


def fig_vmas_bits(table: Optional[Table], out: Path, styles: Optional[dict] = None) -> Optional[Figure]:
    """Final return (median over seeds, seeds as dots) against mean wire bits per message (log x); None
    where no panel has an arm that sends bits."""
    drawn = [(t, rows) for t, rows in (panels(table) if table is not None else [])
             if any((r.get(f"{WIRE}_mean") or 0) > 0 for r in rows)]
    if not drawn:
        return None
    styles = styles or palette([r["_arm"] for _, rows in drawn for r in rows])
    fig, grid = plt.subplots(1, len(drawn), figsize=(5.6 * len(drawn), 6.2), squeeze=False)
    for ax, (title, rows) in zip(grid[0], drawn):
        penalised = any(r["_arm"].lam for r in rows)
        for r in rows:
            a, wire, med = r["_arm"], r.get(f"{WIRE}_mean"), r["median_eval_return"]
            if med is None or wire is None or wire != wire:
                continue
            st, real = styles[a.key], a.channel == "real"
            if wire <= 0:  # sends nothing: no place on a log axis
                what = "the env's own symbols" if a.get("env.comm") else "0 bits"
                ax.axhline(med, color=st.color, ls="--", lw=1.0, label=f"{_label_n(a)}, {what}")
                continue
            ax.plot(*zip(*_seeds(r)), ".", color=st.color, alpha=0.35, ms=4)
            ax.plot([wire], [med], "*" if real else st.marker, color=st.color, ms=12 if real else 7,
                    mec=st.color if real else "white", mew=0.5, ls="", label=_label_n(a))
            if penalised and not real and a.lam is not None:  # arms of one channel differ by λ: say which
                ax.annotate(f"λ={a.lam:g}", (wire, med), textcoords="offset points", xytext=(5, 5), fontsize=7,
                            color=st.color)
        ax.axhline(target_line(rows), color="0.25", ls=":", lw=1.1, label=f"{VMAS_TARGET:g} of real's median")
        best = next(iter(cheapest_reaching(rows).values()), None)
        if best is not None:
            x, y = best[f"{WIRE}_mean"], best["median_eval_return"]
            ax.plot([x], [y], "o", ms=15, mfc="none", mec="k", mew=1.0)
            ax.annotate(f"{best['arm']}\n{_bits_text(x)} bits", (x, y), textcoords="offset points",
                        xytext=(9, -24), fontsize=7, arrowprops={"arrowstyle": "-", "color": "0.3", "lw": 0.6})
        ax.margins(x=0.15)
        _log_x(ax)
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("wire bits per message (log scale)")
        ax.set_ylabel("final team return (median over seeds)")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.16), frameon=False)
    fig.suptitle("vmas: final return against wire bits per message", fontsize=11)
    fig.tight_layout()
    path = out / "vmas_return_vs_bits.png"
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    caption = ("Final evaluation return against mean wire bits per message (log x), one panel per env and training "
               "budget: each arm's median over seeds as a marker (real as a star), its seeds as faint dots, arms "
               f"that send nothing through dcomm as dashed lines. Dotted: {VMAS_TARGET:g} of the best real arm's median (returns "
               f"are negative: real's median / {VMAS_TARGET:g}). Circled: the arm with the fewest wire bits whose "
               f"median reaches that line, among arms with {VMAS_MIN_SEEDS} or more seeds (the table's rule).")
    return Figure(path, "vmas: return against wire bits", caption)
