"""The VMAS report page: final team return per seed and its median against the best real arm of the same env
and training budget (:func:`vmas_table`), and the trade-off figure, return against framed bits per message, a
panel per env and training budget, drawn from that table's rows (the same medians, ratios and target)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Callable, Optional

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from dcomm.report.arms import Arm  # noqa: E402
from dcomm.report.figures import DPI, Figure, bits_text, fig_curves, label_n, log_x, palette  # noqa: E402
from dcomm.report.sections import Context  # noqa: E402
from dcomm.report.stats import median_or_none  # noqa: E402
from dcomm.report.tables import Table, arm_row, config_columns, fmt_summary, summaries  # noqa: E402

#: dcomm-robustness on VMAS: (score key, axis label, what was measured)
ROBUSTNESS = ("mean_return", "mean team return", "the same evaluation episodes at every rate; team return per episode")
VMAS_BITS = ("eval_payload_bits_per_message", "eval_framed_bits_per_message", "eval_env_comm_coded_bits_per_message")
VMAS_RECIPE = ("train.algo", "train.env_steps", "train.lr", "train.lr_anneal")  # with env.* but env.comm
VMAS_TARGET = 0.95  # issue 12: a channel "reaches" real at this fraction of real's median return
VMAS_MIN_SEEDS = 3


#: metrics of runs written before docs/bits.md: earlier name -> name now
LEGACY = {"eval_wire_bits_per_message": "eval_framed_bits_per_message"}


def cheapest_reaching(rows: list[dict[str, Any]], target: float = VMAS_TARGET,
                      min_seeds: int = VMAS_MIN_SEEDS) -> dict[Any, dict[str, Any]]:
    """Per scenario, the row with the fewest mean framed bits per message among those with at least
    ``min_seeds`` seeds whose ratio to real's median is at least ``target``."""
    best: dict[Any, dict[str, Any]] = {}
    for r in rows:
        ratio, wire = r["real_median_over_median"], r.get("eval_framed_bits_per_message_mean")
        if ratio is None or ratio < target or r["n"] < min_seeds or wire is None or math.isnan(wire):
            continue
        if r["scenario"] not in best or wire < best[r["scenario"]]["eval_framed_bits_per_message_mean"]:
            best[r["scenario"]] = r
    return best


def _recipe(arm: Arm) -> tuple:
    """What an arm shares with the real arm it is measured against: the env (its own communication aside,
    an arm of its own) and the training budget."""
    return tuple(sorted((k, repr(v)) for k, v in arm.flat.items()
                        if (k.startswith("env.") and k != "env.comm") or k in VMAS_RECIPE))


def vmas_table(arms: list[Arm]) -> Optional[Table]:
    """Final evaluation return of each VMAS arm per seed and its median, against the median of the best
    real arm with the same env and training budget (returns are negative: ``real / arm`` is 1 at real's
    return, above 1 better)."""
    mine = [a for a in arms if a.task == "vmas" and a.finished]
    if not mine:
        return None
    keys = config_columns(mine)
    medians = {id(a): median_or_none([r.metrics.get("eval_return") for r in a.finished]) for a in mine}
    best_real: dict[tuple, float] = {}
    for a in mine:
        m, recipe = medians[id(a)], _recipe(a)
        if a.channel == "real" and m is not None and m > best_real.get(recipe, -math.inf):
            best_real[recipe] = m
    rows = []
    for a in mine:
        med, real = medians[id(a)], best_real.get(_recipe(a))
        per_seed = {f"eval_return_seed{r.seed}": r.metrics.get("eval_return") for r in a.finished}
        ratio = real / med if real is not None and med is not None and med < 0 and real < 0 else None
        cells = [f"s{r.seed}: {v:.1f}" for r in a.finished if (v := r.metrics.get("eval_return")) is not None]
        rows.append({**arm_row(a, keys), "scenario": a.get("env.scenario"), **per_seed,
                     "median_eval_return": med, "real_median_over_median": ratio, **summaries(a, VMAS_BITS),
                     "_cells": cells, "_arm": a, "_recipe": _recipe(a),
                     "_real_median": real})
    md: list[tuple[str, Callable[[dict[str, Any]], str]]] = [
        ("arm", lambda r: r["arm"]), ("n", lambda r: str(r["n"])),
        ("eval return per seed", lambda r: "; ".join(r["_cells"])),
        ("median", lambda r: "–" if r["median_eval_return"] is None else f"{r['median_eval_return']:.1f}"),
        ("real's median / median", lambda r: "–" if r["real_median_over_median"] is None
         else f"{r['real_median_over_median']:.3f}"),
        ("payload bits/msg", lambda r: fmt_summary(r["_eval_payload_bits_per_message"], 1)),
        ("framed bits/msg", lambda r: fmt_summary(r["_eval_framed_bits_per_message"], 1)),
        ("env's own symbols, coded bits/msg", lambda r: fmt_summary(r["_eval_env_comm_coded_bits_per_message"], 2))]
    caption = ("Final evaluation (one sampled episode in each of the evaluation envs, seeded apart from training): "
               "team return per seed and its median. The ratio divides the median of the best real arm with the "
               "same env and training budget (env.* but env.comm, train.env_steps, lr, lr_anneal, algo) by this "
               "arm's (– where there is none). Returns are negative, so 1 is real's return and below 1 is worse. "
               "Bits: mean ± 95% t-CI over seeds; framed bits are the channel's framed stream; the env's own "
               "communication (`env.comm`) sends nothing through dcomm, and its symbols are counted apart, as one "
               "entropy-coded stream.")
    for scenario, r in cheapest_reaching(rows).items():
        caption += (f" Fewest framed bits per message at >= {VMAS_TARGET:g} of real with {VMAS_MIN_SEEDS} or more "
                    f"seeds, {scenario}: {r['arm']}, {r['eval_framed_bits_per_message_mean']:.1f} "
                    f"(ratio {r['real_median_over_median']:.3f}).")
    return Table("vmas_returns", "vmas: final return per seed and median, against real", caption, rows, md)


FRAMED = "eval_framed_bits_per_message"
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
    return [(float(r.metrics[FRAMED]), float(r.metrics["eval_return"])) for r in row["_arm"].finished
            if r.metrics.get(FRAMED) is not None and r.metrics.get("eval_return") is not None]


def fig_vmas_bits(table: Optional[Table], out: Path, styles: Optional[dict] = None) -> Optional[Figure]:
    """Final return (median over seeds, seeds as dots) against mean framed bits per message (log x); None
    where no panel has an arm that sends bits."""
    drawn = [(t, rows) for t, rows in (panels(table) if table is not None else [])
             if any((r.get(f"{FRAMED}_mean") or 0) > 0 for r in rows)]
    if not drawn:
        return None
    styles = styles or palette([r["_arm"] for _, rows in drawn for r in rows])
    fig, grid = plt.subplots(1, len(drawn), figsize=(5.6 * len(drawn), 6.2), squeeze=False)
    for ax, (title, rows) in zip(grid[0], drawn):
        penalised = any(r["_arm"].lam for r in rows)
        for r in rows:
            a, wire, med = r["_arm"], r.get(f"{FRAMED}_mean"), r["median_eval_return"]
            if med is None or wire is None or wire != wire:
                continue
            st, real = styles[a.key], a.channel == "real"
            if wire <= 0:  # sends nothing: no place on a log axis
                what = "the env's own symbols" if a.get("env.comm") else "0 bits"
                ax.axhline(med, color=st.color, ls="--", lw=1.0, label=f"{label_n(a)}, {what}")
                continue
            ax.plot(*zip(*_seeds(r)), ".", color=st.color, alpha=0.35, ms=4)
            ax.plot([wire], [med], "*" if real else st.marker, color=st.color, ms=12 if real else 7,
                    mec=st.color if real else "white", mew=0.5, ls="", label=label_n(a))
            if penalised and not real and a.lam is not None:  # arms of one channel differ by λ: say which
                ax.annotate(f"λ={a.lam:g}", (wire, med), textcoords="offset points", xytext=(5, 5), fontsize=7,
                            color=st.color)
        ax.axhline(target_line(rows), color="0.25", ls=":", lw=1.1, label=f"{VMAS_TARGET:g} of real's median")
        best = next(iter(cheapest_reaching(rows).values()), None)
        if best is not None:
            x, y = best[f"{FRAMED}_mean"], best["median_eval_return"]
            ax.plot([x], [y], "o", ms=15, mfc="none", mec="k", mew=1.0)
            ax.annotate(f"{best['arm']}\n{bits_text(x)} bits", (x, y), textcoords="offset points",
                        xytext=(9, -24), fontsize=7, arrowprops={"arrowstyle": "-", "color": "0.3", "lw": 0.6})
        ax.margins(x=0.15)
        log_x(ax)
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("framed bits per message (log scale)")
        ax.set_ylabel("final team return (median over seeds)")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.16), frameon=False)
    fig.suptitle("vmas: final return against framed bits per message", fontsize=11)
    fig.tight_layout()
    path = out / "vmas_return_vs_bits.png"
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    caption = ("Final evaluation return against mean framed bits per message (log x), one panel per env and training "
               "budget: each arm's median over seeds as a marker (real as a star), its seeds as faint dots, arms "
               f"that send nothing through dcomm as dashed lines. Dotted: {VMAS_TARGET:g} of the best real arm's median (returns "
               f"are negative: real's median / {VMAS_TARGET:g}). Circled: the arm with the fewest framed bits whose "
               f"median reaches that line, among arms with {VMAS_MIN_SEEDS} or more seeds (the table's rule).")
    return Figure(path, "vmas: return against framed bits", caption)


def sections(arms: list[Arm], ctx: Context) -> tuple[list[Table], list[Figure]]:
    """The returns table, the return-against-framed-bits figure, and the train.csv curves."""
    t = vmas_table(arms)
    figures = [fig_vmas_bits(t, ctx.out, ctx.styles), fig_curves(ctx.task, arms, ctx.out, ctx.styles)]
    return ([t] if t is not None else []), [f for f in figures if f is not None]


__all__ = ["ROBUSTNESS", "VMAS_BITS", "VMAS_MIN_SEEDS", "VMAS_RECIPE", "VMAS_TARGET", "cheapest_reaching",
           "fig_vmas_bits", "panels", "sections", "target_line", "vmas_table"]
