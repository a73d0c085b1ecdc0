"""The grid task's report page: env steps to the target length ratio per arm (per seed and the median, with the
final evaluation), and thesis Figs. 3 and 4 (episode length and return against env steps, by channel and by
capacity)."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Callable, Optional, Sequence

from dcomm.report.arms import Arm
from dcomm.report.figures import RAGGED_NOTE, Figure, curves
from dcomm.report.sections import Context
from dcomm.report.stats import median_or_none
from dcomm.report.tables import Table, arm_row, config_columns, fmt_summary, summaries

RL_KEYS = ("channel.levels", "model.message_size", "loss.lam")
RL_METRICS = ("eval_success_rate", "eval_len_over_oracle", "eval_mean_length", "eval_mean_return",
              "eval_return_over_oracle", "eval_payload_bits_per_message", "eval_huffman_bits_per_message",
              "eval_huffman_repeat_bits_per_message", "eval_entropy_bits_per_message", "eval_on_change_bits_per_episode",
              "eval_messages_sent_per_episode")
NOT_REACHED = "not reached"
#: dcomm-robustness on the grid: (score key, axis label, what was measured)
ROBUSTNESS = ("return_over_oracle", "return / oracle return",
              "the same evaluation episodes at every rate; team return over the shortest paths' return")


#: metrics of runs written before docs/bits.md: earlier name -> name now
LEGACY = {f"{p}{old}": f"{p}{new}" for p in ("eval_", "greedy_", "final_", "")
          for old, new in (("wire_bits_per_message_framed", "framed_bits_per_message"),
                           ("wire_bits_per_message_memory", "huffman_repeat_bits_per_message"),
                           ("wire_bits_per_message", "huffman_bits_per_message"),
                           ("wire_bits_per_episode", "on_change_bits_per_episode"))}


def fmt_steps(v: Optional[float]) -> str:
    """Env steps as ``1.5M``, ``40k``, ``512``; :data:`NOT_REACHED` for None."""
    if v is None:
        return NOT_REACHED
    if v >= 1e6:
        return f"{v / 1e6:.3g}M"
    if v >= 1e4:
        return f"{v / 1e3:.3g}k"
    return f"{v:.0f}"


def rl_table(arms: list[Arm]) -> Optional[Table]:
    """Env steps to the target length ratio per arm: per seed and the median, plus final evaluation."""
    grid = [a for a in arms if a.task == "gridnav"]
    if not grid:
        return None
    seeds = sorted({r.seed for a in grid for r in a.runs if r.seed is not None})
    keys = config_columns(grid, RL_KEYS)
    rows = []
    for a in grid:
        per_seed: dict[int, Optional[float]] = {}
        cells: list[str] = []
        for r in sorted(a.runs, key=lambda r: (r.seed is None, r.seed)):
            if r.status == "finished":
                v = r.metrics.get("steps_to_target")
                per_seed[r.seed] = v
                cells.append(f"s{r.seed}: {fmt_steps(v)}")
            else:
                cells.append(f"s{r.seed}: (unfinished, {r.rows} rows)")
        ratios = {r.metrics.get("target_ratio") for r in a.finished}
        med = median_or_none(list(per_seed.values())) if per_seed else None
        row = {**arm_row(a, keys), "target_ratio": ratios.pop() if len(ratios) == 1 else None,
               "env_steps": max((r.metrics.get("env_steps", 0) for r in a.finished), default=None),
               "median_steps_to_target": (NOT_REACHED if med is None else med) if per_seed else None,
               **{f"steps_to_target_seed{s}": (NOT_REACHED if per_seed[s] is None else per_seed[s])
                  for s in seeds if s in per_seed},
               **summaries(a, RL_METRICS), "_cells": cells, "_median": med}
        rows.append(row)
    md: list[tuple[str, Callable[[dict[str, Any]], str]]] = [
        ("arm", lambda r: r["arm"]),
        ("median steps to target", lambda r: fmt_steps(r["_median"]) if r["n"] else "–"),
        ("per seed", lambda r: "; ".join(r["_cells"])),
        ("env steps", lambda r: fmt_steps(r["env_steps"]) if r["env_steps"] else "–"),
        ("eval success", lambda r: fmt_summary(r["_eval_success_rate"], 3)),
        ("eval length / oracle", lambda r: fmt_summary(r["_eval_len_over_oracle"], 3)),
        ("eval return / oracle", lambda r: fmt_summary(r["_eval_return_over_oracle"], 3)),
        ("eval payload bits/msg", lambda r: fmt_summary(r["_eval_payload_bits_per_message"], 1)),
        ("eval Huffman bits/msg", lambda r: fmt_summary(r["_eval_huffman_bits_per_message"], 1)),
        ("with a repeat codeword", lambda r: fmt_summary(r["_eval_huffman_repeat_bits_per_message"], 1)),
        ("entropy-coded bits/msg", lambda r: fmt_summary(r["_eval_entropy_bits_per_message"], 1)),
        ("send on change: bits/episode", lambda r: fmt_summary(r["_eval_on_change_bits_per_episode"], 2)),
        ("messages sent/episode", lambda r: fmt_summary(r["_eval_messages_sent_per_episode"], 2)),
    ]
    caption = ("Steps to target: metrics.json `steps_to_target`, the first evaluation point at which mean "
               "episode length <= target_ratio x the oracle length held at two evaluations in a row; "
               f"'{NOT_REACHED}' where it never did (a seed not reached counts as above every number for the "
               "median). Final evaluation (eval_*): one sampled episode per env, mean ± 95% t-CI over seeds; "
               "return / oracle is the team return over the shortest-path return; bits as docs/bits.md names them; "
               "Huffman: the whole-message code fitted on held-out episodes (channels that send symbols); with a "
               "repeat codeword: the same code plus a codeword for 'same as the sender's previous message'; entropy-coded: every "
               "step's message in one ANS stream under priors fitted on held-out episodes; send on change: per sender episode, a change flag per step "
               "and each changed message as one word (docs/design.md).")
    return Table("rl_steps_to_target", "RL: env steps to target per channel arm", caption, rows, md)


def fig_rl(arms: Sequence[Arm], out: Path, name: str, title: str, styles: Optional[dict] = None
           ) -> Optional[Figure]:
    """Thesis Figs. 3/4: mean episode length and return against env steps, one band per arm."""
    path = curves(arms, "env_steps", [("mean_length", "mean episode length"), ("mean_return", "mean team return")],
                  out / f"{name}.png", title, "env steps", styles)
    if path is None:
        return None
    return Figure(path, title, "Training episodes that ended between evaluation points (train.csv), by env steps; "
                  "a window in which no episode of a run ended (NaN) leaves that run out of the mean there. "
                  + RAGGED_NOTE.replace("epochs under early stopping", "points when unfinished"))


def split_rl(arms: Sequence[Arm]) -> tuple[list[Arm], list[Arm]]:
    """(Fig. 3 arms: channel types, Fig. 4 arms: capacity = levels x message length)."""
    grid = [a for a in arms if a.task == "gridnav"]
    discrete = [a for a in grid if a.channel == "discrete"]
    capacity = [a for a in grid if a.channel in ("discrete", "real")]
    fig4 = capacity if len({(a.get("channel.levels"), a.get("model.message_size")) for a in discrete}) >= 2 else []
    other = any(a.channel not in ("discrete", "real") for a in grid)
    fig3 = grid if (other or not fig4) else []
    return fig3, fig4


def sections(arms: list[Arm], ctx: Context) -> tuple[list[Table], list[Figure]]:
    """The steps-to-target table, then Fig. 3 (by channel) and Fig. 4 (by capacity) where they have arms."""
    t = rl_table(arms)
    fig3_arms, fig4_arms = split_rl(arms)
    figures = []
    if fig3_arms:
        figures.append(fig_rl(fig3_arms, ctx.out, "fig3_rl_channels", "Fig. 3: grid task by channel", ctx.styles))
    if fig4_arms:
        figures.append(fig_rl(fig4_arms, ctx.out, "fig4_rl_capacity",
                              "Fig. 4: grid task by capacity (levels x message length)", ctx.styles))
    return ([t] if t is not None else []), [f for f in figures if f is not None]


__all__ = ["NOT_REACHED", "RL_KEYS", "RL_METRICS", "ROBUSTNESS", "fig_rl", "fmt_steps", "rl_table", "sections",
           "split_rl"]
