"""The report's tables (thesis Tables 2 and 3, RL steps to target, VMAS returns) as CSV rows and Markdown."""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Optional

from dcomm import reference
from dcomm.report.arms import Arm, is_number, key_rank, series_key
from dcomm.report.stats import Summary, median_or_none

CORA_KEYS = ("channel.levels", "loss.lam", "model.hidden")  # the thesis tables' columns, from the effective config
RL_KEYS = ("channel.levels", "model.message_size", "loss.lam")
CORA_METRICS = ("val_acc", "test_acc", "expected_bits_per_edge", "payload_bits_per_edge", "wire_bits_per_edge",
                "huffman_bits_per_edge", "entropy_bits_per_edge", "rate_bits_per_edge", "prior_bits",
                "best_epoch", "epochs_run")  # the coded accountings and prior_bits: channels that send symbols
RL_METRICS = ("eval_success_rate", "eval_len_over_oracle", "eval_mean_length", "eval_mean_return",
              "eval_return_over_oracle", "eval_payload_bits_per_message", "eval_wire_bits_per_message",
              "eval_wire_bits_per_message_memory", "eval_entropy_bits_per_message", "eval_wire_bits_per_episode",
              "eval_messages_sent_per_episode")
NOT_REACHED = "not reached"
# the thesis's tables: real-valued baselines, Table 2 on the discrete channel at 8 features per head
BASELINES = ("real",)
THESIS2_CHANNEL = "discrete"
THESIS_HIDDEN = 8
# keys of metrics.json that describe a run rather than measure it
DESCRIPTORS = ("seed", "levels", "lam", "message_size", "target_ratio")


@dataclass
class Table:
    """Rows of raw values (written to CSV) and the Markdown view of them."""

    name: str
    title: str
    caption: str
    rows: list[dict[str, Any]]
    markdown: list[tuple[str, Callable[[dict[str, Any]], str]]] = field(default_factory=list)
    transposed: bool = False  # Markdown: a row per column of ``markdown`` (after the first), a column per row

    @property
    def columns(self) -> list[str]:
        cols: list[str] = []
        for row in self.rows:
            cols += [k for k in row if k not in cols and not k.startswith("_")]
        return cols

    def write_csv(self, path: Path) -> None:
        with open(path, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=self.columns, restval="")
            w.writeheader()
            for row in self.rows:
                w.writerow({k: _csv_value(v) for k, v in row.items() if not k.startswith("_")})

    def to_markdown(self) -> str:
        if self.transposed:
            (_, name), *cells = self.markdown
            head = "| | " + " | ".join(name(r).replace("|", "\\|") for r in self.rows) + " |"
            rule = "|---|" + "|".join("---" for _ in self.rows) + "|"
            body = [f"| {h} | " + " | ".join(fn(r) for r in self.rows) + " |" for h, fn in cells]
            return "\n".join([head, rule, *body])
        head = "| " + " | ".join(h for h, _ in self.markdown) + " |"
        rule = "|" + "|".join("---" for _ in self.markdown) + "|"
        body = ["| " + " | ".join(fn(row) for _, fn in self.markdown) + " |" for row in self.rows]
        return "\n".join([head, rule, *body])


def _csv_value(v: Any) -> Any:
    if isinstance(v, float):
        return "" if math.isnan(v) else repr(v)
    return "" if v is None else v


def fmt_summary(s: Summary, digits: int) -> str:
    if s.n == 0:
        return "–"
    if s.n == 1 or math.isnan(s.ci):
        return f"{s.mean:.{digits}f}"
    return f"{s.mean:.{digits}f} ± {s.ci:.{digits}f}"


def fmt_steps(v: Optional[float]) -> str:
    if v is None:
        return NOT_REACHED
    if v >= 1e6:
        return f"{v / 1e6:.3g}M"
    if v >= 1e4:
        return f"{v / 1e3:.3g}k"
    return f"{v:.0f}"


def _num(v: float) -> str:
    return "–" if v is None or math.isnan(v) else f"{v:.0f}"


def _summaries(arm: Arm, keys: tuple[str, ...], prefix: str = "") -> dict[str, Any]:
    row: dict[str, Any] = {}
    for key in keys:
        s = arm.summary(key)
        row[f"{prefix}{key}_mean"], row[f"{prefix}{key}_ci95"] = s.mean, s.ci
        row[f"_{key}"] = s
    return row


def config_columns(arms: list[Arm], always: tuple[str, ...] = ()) -> list[str]:
    """The effective-config keys a table shows per arm: those its labels use, and ``always`` where present."""
    keys = {k for a in arms for k, _ in a.parts} | {k for k in always if any(k in a.flat for a in arms)}
    return sorted(keys, key=key_rank)


def _arm_row(arm: Arm, keys: list[str]) -> dict[str, Any]:
    return {"arm": arm.label, "task": arm.task, "channel": arm.channel, **{k: arm.get(k) for k in keys},
            "n": len(arm.finished), "seeds": " ".join(str(r.seed) for r in arm.finished),
            "unfinished": len(arm.unfinished), "duplicates_merged": len(arm.duplicates),
            "overrides": " ".join(arm.overrides)}


def split_cora(arms: list[Arm]) -> tuple[list[Arm], list[Arm]]:
    """(Table 2 arms, Table 3 arms). A series (effective config but λ) with any λ > 0, or trained with
    a rate term (``loss.rate`` > 0), goes to Table 3, the others to Table 2; the thesis's real-valued
    baselines go in both."""
    cora = [a for a in arms if a.task == "cora"]
    real = [a for a in cora if a.channel in BASELINES]
    penalized = {series_key(a) for a in cora if a.channel not in BASELINES
                 and ((a.lam or 0) > 0 or (a.get("loss.rate", 0.0) or 0) > 0)}
    t3 = [a for a in cora if a.channel not in BASELINES and series_key(a) in penalized]
    t2 = [a for a in cora if a.channel not in BASELINES and series_key(a) not in penalized]
    if t3:
        t3 = t3 + real
    if t2 or (cora and not t3):
        t2 = real + t2
    return t2, t3


def _thesis2() -> dict[str, float]:
    return {r["levels"]: float(r["val_accuracy"]) for r in reference.load("table2")}


def _thesis2_key(a: Arm) -> Optional[str]:
    """The thesis Table 2 row of an arm: its M at λ = 0 and 8 features per head (the GAT default the
    thesis used), or the real row."""
    hidden, levels = a.get("model.hidden"), a.get("channel.levels")
    if hidden is not None and hidden != THESIS_HIDDEN:
        return None
    if a.channel == "real":
        return "real"
    if a.channel == THESIS2_CHANNEL and not a.lam and is_number(levels):
        return str(int(levels))
    return None


def _thesis3_match(a: Arm) -> Optional[dict[str, str]]:
    """The thesis Table 3 row of the same channel, features per head, M and λ."""
    hidden, levels, lam = a.get("model.hidden"), a.get("channel.levels"), a.lam
    for r in reference.load("table3"):
        if r["channel"] != a.channel or not is_number(hidden) or int(r["message_length"]) != int(hidden):
            continue
        if not r["levels"]:  # the real rows: no M, no λ
            return r
        if is_number(levels) and int(levels) == int(r["levels"]) and lam is not None \
                and math.isclose(float(r["lambda"]), lam, rel_tol=1e-9, abs_tol=1e-15):
            return r
    return None


def _cora_markdown(thesis_bits: bool) -> list[tuple[str, Callable[[dict[str, Any]], str]]]:
    cols: list[tuple[str, Callable[[dict[str, Any]], str]]] = [
        ("arm", lambda r: r["arm"]),
        ("n", lambda r: f"{r['n']}" + (f" (+{r['unfinished']} unfinished)" if r["unfinished"] else "")),
        ("val acc", lambda r: fmt_summary(r["_val_acc"], 4)),
        ("thesis val acc", lambda r: "–" if r["thesis_val_acc"] is None else f"{r['thesis_val_acc']:.4f}"),
        ("test acc", lambda r: fmt_summary(r["_test_acc"], 4)),
        ("expected bits/edge", lambda r: fmt_summary(r["_expected_bits_per_edge"], 1)),
    ]
    if thesis_bits:
        cols.append(("thesis bits/edge",
                     lambda r: "–" if r["thesis_bits_per_edge"] is None else f"{r['thesis_bits_per_edge']:g}"))
    cols += [("payload bits/edge", lambda r: fmt_summary(r["_payload_bits_per_edge"], 1)),
             ("wire bits/edge", lambda r: fmt_summary(r["_wire_bits_per_edge"], 1)),
             ("Huffman bits/edge", lambda r: fmt_summary(r["_huffman_bits_per_edge"], 1)),
             ("entropy-coded bits/edge", lambda r: fmt_summary(r["_entropy_bits_per_edge"], 1)),
             ("epochs (best)", lambda r: f"{_num(r['epochs_run_mean'])} ({_num(r['best_epoch_mean'])})")]
    return cols


CODED_NOTE = ("Huffman: each layer's whole messages as codewords of a Huffman code fitted on another noise draw; "
              "entropy-coded: one ANS stream per layer under the learned prior, header included (the CSV adds "
              "`rate_bits_per_edge`, the prior's own estimate of the same symbols, and `prior_bits`, the cost of "
              "sending the priors once, not per edge); – for channels that send no symbols.")


def table2(arms: list[Arm]) -> Optional[Table]:
    """Thesis Table 2: accuracy by message levels M (and the real channel), thesis values beside."""
    if not arms:
        return None
    thesis = _thesis2()
    keys = config_columns(arms, CORA_KEYS)
    rows = []
    for a in arms:
        key = _thesis2_key(a)
        rows.append({**_arm_row(a, keys), **_summaries(a, CORA_METRICS),
                     "thesis_val_acc": thesis.get(key) if key else None})
    caption = ("Mean ± 95% Student-t CI over the finished seeds (n). Accuracy at the epoch of best validation "
               "accuracy. The thesis reports validation accuracy only (thesis Table 2, "
               "`dcomm.reference.load('table2')`), matched on M at λ = 0 and 8 features per head "
               "(`model.hidden`); its "
               "real row likewise. "
               "Bits per edge summed over both layers' message elements. " + CODED_NOTE)
    return Table("table2_cora_levels", "Table 2: Cora accuracy by message levels M", caption, rows,
                 _cora_markdown(thesis_bits=False))


def table3(arms: list[Arm]) -> Optional[Table]:
    """Thesis Table 3: accuracy and bits by lambda and M, thesis values beside."""
    if not arms:
        return None
    keys = config_columns(arms, CORA_KEYS)
    rows = []
    for a in arms:
        ref = _thesis3_match(a)
        rows.append({**_arm_row(a, keys), **_summaries(a, CORA_METRICS),
                     "thesis_val_acc": float(ref["val_accuracy"]) if ref else None,
                     "thesis_bits_per_edge": float(ref["bits_per_edge"]) if ref else None})
    caption = ("Mean ± 95% Student-t CI over the finished seeds (n). Thesis columns: thesis Table 3 "
               "(`dcomm.reference.load('table3')`, validation accuracy, its own bits accounting: its real "
               "baseline is 3840 bits per edge where ours is 32 x 71 = 2272), matched on M, lambda and "
               "features per head (`channel.levels`, `loss.lam`, `model.hidden`); – where the thesis has no "
               "such row. " + CODED_NOTE)
    return Table("table3_cora_penalty", "Table 3: Cora accuracy and bits per edge by λ and M", caption, rows,
                 _cora_markdown(thesis_bits=True))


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
        row = {**_arm_row(a, keys), "target_ratio": ratios.pop() if len(ratios) == 1 else None,
               "env_steps": max((r.metrics.get("env_steps", 0) for r in a.finished), default=None),
               "median_steps_to_target": (NOT_REACHED if med is None else med) if per_seed else None,
               **{f"steps_to_target_seed{s}": (NOT_REACHED if per_seed[s] is None else per_seed[s])
                  for s in seeds if s in per_seed},
               **_summaries(a, RL_METRICS), "_cells": cells, "_median": med}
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
        ("eval wire bits/msg", lambda r: fmt_summary(r["_eval_wire_bits_per_message"], 1)),
        ("with memory", lambda r: fmt_summary(r["_eval_wire_bits_per_message_memory"], 1)),
        ("entropy-coded bits/msg", lambda r: fmt_summary(r["_eval_entropy_bits_per_message"], 1)),
        ("send on change: bits/episode", lambda r: fmt_summary(r["_eval_wire_bits_per_episode"], 2)),
        ("messages sent/episode", lambda r: fmt_summary(r["_eval_messages_sent_per_episode"], 2)),
    ]
    caption = ("Steps to target: metrics.json `steps_to_target`, the first evaluation point at which mean "
               "episode length <= target_ratio x the oracle length held at two evaluations in a row; "
               f"'{NOT_REACHED}' where it never did (a seed not reached counts as above every number for the "
               "median). Final evaluation (eval_*): one sampled episode per env, mean ± 95% t-CI over seeds; "
               "return / oracle is the team return over the shortest-path return; wire bits: the "
               "whole-message Huffman code fitted on held-out episodes (channels that send symbols); with memory: "
               "the same code plus a codeword for 'same as the sender's previous message'; entropy-coded: every "
               "step's message in one ANS stream; send on change: per sender episode, a change flag per step "
               "and each changed message as one word (docs/design.md).")
    return Table("rl_steps_to_target", "RL: env steps to target per channel arm", caption, rows, md)


VMAS_BITS = ("eval_payload_bits_per_message", "eval_wire_bits_per_message", "eval_env_comm_coded_bits_per_message")
VMAS_RECIPE = ("train.algo", "train.env_steps", "train.lr", "train.lr_anneal")  # with env.* but env.comm
VMAS_TARGET = 0.95  # issue 12: a channel "reaches" real at this fraction of real's median return
VMAS_MIN_SEEDS = 3


def cheapest_reaching(rows: list[dict[str, Any]], target: float = VMAS_TARGET,
                      min_seeds: int = VMAS_MIN_SEEDS) -> dict[Any, dict[str, Any]]:
    """Per scenario, the row with the fewest mean wire bits per message among those with at least
    ``min_seeds`` seeds whose ratio to real's median is at least ``target``."""
    best: dict[Any, dict[str, Any]] = {}
    for r in rows:
        ratio, wire = r["real_median_over_median"], r.get("eval_wire_bits_per_message_mean")
        if ratio is None or ratio < target or r["n"] < min_seeds or wire is None or math.isnan(wire):
            continue
        if r["scenario"] not in best or wire < best[r["scenario"]]["eval_wire_bits_per_message_mean"]:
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
        rows.append({**_arm_row(a, keys), "scenario": a.get("env.scenario"), **per_seed,
                     "median_eval_return": med, "real_median_over_median": ratio, **_summaries(a, VMAS_BITS),
                     "_cells": cells, "_arm": a, "_recipe": _recipe(a),
                     "_real_median": real})
    md: list[tuple[str, Callable[[dict[str, Any]], str]]] = [
        ("arm", lambda r: r["arm"]), ("n", lambda r: str(r["n"])),
        ("eval return per seed", lambda r: "; ".join(r["_cells"])),
        ("median", lambda r: "–" if r["median_eval_return"] is None else f"{r['median_eval_return']:.1f}"),
        ("real's median / median", lambda r: "–" if r["real_median_over_median"] is None
         else f"{r['real_median_over_median']:.3f}"),
        ("payload bits/msg", lambda r: fmt_summary(r["_eval_payload_bits_per_message"], 1)),
        ("wire bits/msg", lambda r: fmt_summary(r["_eval_wire_bits_per_message"], 1)),
        ("env's own symbols, coded bits/msg", lambda r: fmt_summary(r["_eval_env_comm_coded_bits_per_message"], 2))]
    caption = ("Final evaluation (one sampled episode in each of the evaluation envs, seeded apart from training): "
               "team return per seed and its median. The ratio divides the median of the best real arm with the "
               "same env and training budget (env.* but env.comm, train.env_steps, lr, lr_anneal, algo) by this "
               "arm's (– where there is none). Returns are negative, so 1 is real's return and below 1 is worse. "
               "Bits: mean ± 95% t-CI over seeds; wire bits are the channel's framed stream; the env's own "
               "communication (`env.comm`) sends nothing through dcomm, and its symbols are counted apart, as one "
               "entropy-coded stream.")
    for scenario, r in cheapest_reaching(rows).items():
        caption += (f" Fewest wire bits per message at >= {VMAS_TARGET:g} of real with {VMAS_MIN_SEEDS} or more "
                    f"seeds, {scenario}: {r['arm']}, {r['eval_wire_bits_per_message_mean']:.1f} "
                    f"(ratio {r['real_median_over_median']:.3f}).")
    return Table("vmas_returns", "vmas: final return per seed and median, against real", caption, rows, md)


def is_timing(key: str) -> bool:
    """Wall-clock measurements (``train_seconds``, ``env_steps_per_s``): they vary with the machine."""
    k = key.lower()
    return k == "seconds" or k.endswith(("_seconds", "per_s", "_per_second"))


def numeric_metrics(arms: list[Arm]) -> list[str]:
    """Every numeric top-level metrics.json key of the finished runs (descriptors and timings left
    out), in the order first seen."""
    keys: dict[str, None] = {}
    for a in arms:
        for r in a.finished:
            for k, v in r.metrics.items():
                if k not in DESCRIPTORS and not is_timing(k) and is_number(v):
                    keys[k] = None
    return list(keys)


def fmt_auto(s: Summary) -> str:
    """Mean (4 significant digits) ± CI (2), for metrics of unknown scale."""
    if s.n == 0:
        return "–"
    if s.n == 1 or math.isnan(s.ci):
        return f"{s.mean:.4g}"
    return f"{s.mean:.4g} ± {s.ci:.2g}"


def metrics_table(task: str, arms: list[Arm]) -> Optional[Table]:
    """Every numeric metric of a task's arms, mean ± 95% t-CI over seeds: what any task gets."""
    mine = [a for a in arms if (a.task or "?") == task]
    keys = numeric_metrics(mine)
    if not mine:
        return None
    cols = config_columns(mine)
    rows = [{**_arm_row(a, cols), **_summaries(a, tuple(keys))} for a in mine]
    md: list[tuple[str, Callable[[dict[str, Any]], str]]] = [
        ("arm", lambda r: r["arm"]),
        ("n", lambda r: f"{r['n']}" + (f" (+{r['unfinished']} unfinished)" if r["unfinished"] else ""))]
    md += [(k, (lambda key: lambda r: fmt_auto(r[f"_{key}"]))(k)) for k in keys]
    caption = (f"Every numeric metrics.json key of task `{task}` (timings such as `*_seconds` and `*per_s` left "
               "out): mean ± 95% Student-t CI over the finished seeds (n).")
    name = "".join(c if c.isalnum() or c in "-_" else "_" for c in task)
    t = Table(f"{name}_metrics", f"{task}: all metrics by arm", caption, rows, md)
    if len(keys) > 6 and len(mine) <= 8:  # long and narrow reads better turned: a row per metric
        t.transposed = True
    return t
