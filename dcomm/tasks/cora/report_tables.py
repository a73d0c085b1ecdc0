"""Cora's report tables: thesis Tables 2 and 3 (accuracy and bits per edge by M and λ, the thesis's numbers
beside, matched on M, λ and features per head)."""

from __future__ import annotations

import math
from typing import Any, Callable, Optional

from dcomm import reference
from dcomm.report.arms import Arm, is_number, series_key
from dcomm.report.tables import Table, arm_row, config_columns, fmt_summary, framed_note, summaries

CORA_KEYS = ("channel.levels", "loss.lam", "model.hidden")  # the thesis tables' columns, from the effective config
CORA_METRICS = ("val_acc", "test_acc", "expected_bits_per_edge", "payload_bits_per_edge", "framed_bits_per_edge",
                "huffman_bits_per_edge", "entropy_bits_per_edge", "rate_bits_per_edge", "prior_bits",
                "best_epoch", "epochs_run")  # the coded accountings and prior_bits: channels that send symbols
# the thesis's tables: real-valued baselines, Table 2 on the discrete channel at 8 features per head
BASELINES = ("real",)
THESIS2_CHANNEL = "discrete"
THESIS_HIDDEN = 8


def graph_name(arms: list[Arm]) -> str:
    """The graph the arms ran on (``task.dataset``, or a user loader's path), joined if several."""
    names = sorted({str(a.get("task.loader") or a.get("task.dataset") or "Cora") for a in arms})
    return " / ".join(names) if names else "Cora"


def in_thesis_setting(a: Arm) -> bool:
    """Whether an arm is the thesis's experiment: the GAT on Cora's standard split (other graphs, layers or
    splits have no thesis number to stand beside)."""
    return (a.get("task.loader") is None and a.get("task.dataset", "Cora") == "Cora"
            and a.get("task.split.kind", "standard") == "standard" and a.get("model.name", "gat") == "gat")


def _num(v: float) -> str:
    return "–" if v is None or math.isnan(v) else f"{v:.0f}"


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
    if not in_thesis_setting(a) or (hidden is not None and hidden != THESIS_HIDDEN):
        return None
    if a.channel == "real":
        return "real"
    if a.channel == THESIS2_CHANNEL and not a.lam and is_number(levels):
        return str(int(levels))
    return None


def _thesis3_match(a: Arm) -> Optional[dict[str, str]]:
    """The thesis Table 3 row of the same channel, features per head, M and λ."""
    hidden, levels, lam = a.get("model.hidden"), a.get("channel.levels"), a.lam
    if not in_thesis_setting(a):
        return None
    for r in reference.load("table3"):
        if r["channel"] != a.channel or not is_number(hidden) or int(r["message_length"]) != int(hidden):
            continue
        if not r["levels"]:  # the real rows: no M, no λ
            return r
        if is_number(levels) and int(levels) == int(r["levels"]) and lam is not None \
                and math.isclose(float(r["lambda"]), lam, rel_tol=1e-9, abs_tol=1e-15):
            return r
    return None


def _cora_markdown(thesis_bits: bool, thesis: bool = True) -> list[tuple[str, Callable[[dict[str, Any]], str]]]:
    """The table's columns; the thesis's only where some arm has a thesis row (``thesis``)."""
    cols: list[tuple[str, Callable[[dict[str, Any]], str]]] = [
        ("arm", lambda r: r["arm"]),
        ("n", lambda r: f"{r['n']}" + (f" (+{r['unfinished']} unfinished)" if r["unfinished"] else "")),
        ("val acc", lambda r: fmt_summary(r["_val_acc"], 4)),
        ("thesis val acc", lambda r: "–" if r["thesis_val_acc"] is None else f"{r['thesis_val_acc']:.4f}"),
        ("test acc", lambda r: fmt_summary(r["_test_acc"], 4)),
        ("expected bits/edge", lambda r: fmt_summary(r["_expected_bits_per_edge"], 1)),
    ]
    if not thesis:
        cols = [c for c in cols if not c[0].startswith("thesis")]
    if thesis_bits and thesis:
        cols.append(("thesis bits/edge",
                     lambda r: "–" if r["thesis_bits_per_edge"] is None else f"{r['thesis_bits_per_edge']:g}"))
    cols += [("payload bits/edge", lambda r: fmt_summary(r["_payload_bits_per_edge"], 1)),
             ("framed bits/edge", lambda r: fmt_summary(r["_framed_bits_per_edge"], 1)),
             ("Huffman bits/edge", lambda r: fmt_summary(r["_huffman_bits_per_edge"], 1)),
             ("entropy-coded bits/edge", lambda r: fmt_summary(r["_entropy_bits_per_edge"], 1)),
             ("epochs (best)", lambda r: f"{_num(r['epochs_run_mean'])} ({_num(r['best_epoch_mean'])})")]
    return cols


CODED_NOTE = ("Huffman: each layer's whole messages as codewords of a Huffman code fitted on the other half of "
              "the edges under another noise draw; entropy-coded: one ANS stream per layer under the prior as "
              "training left it, header included (the CSV adds `rate_bits_per_edge`, that prior's information "
              "content of the same symbols, and `prior_bits`, the cost of sending the priors once, not per edge); "
              "– for channels that send no symbols.")


THESIS2_NOTE = ("The thesis reports validation accuracy only (thesis Table 2, `dcomm.reference.load('table2')`), "
                "matched on M at λ = 0 and 8 features per head (`model.hidden`) for the GAT on Cora's standard split; "
                "its real row likewise (– elsewhere). ")
THESIS3_NOTE = ("Thesis columns: thesis Table 3 (`dcomm.reference.load('table3')`, validation accuracy, its own bits "
                "accounting: its real baseline is 3840 bits per edge where ours is 32 x 71 = 2272), matched on M, "
                "lambda and features per head (`channel.levels`, `loss.lam`, `model.hidden`) for the GAT on Cora's "
                "standard split; – where the thesis has no such row. ")


def table2(arms: list[Arm]) -> Optional[Table]:
    """Thesis Table 2: accuracy by message levels M (and the real channel), thesis values beside."""
    if not arms:
        return None
    thesis = _thesis2()
    keys = config_columns(arms, CORA_KEYS)
    rows = []
    for a in arms:
        key = _thesis2_key(a)
        rows.append({**arm_row(a, keys), **summaries(a, CORA_METRICS),
                     "thesis_val_acc": thesis.get(key) if key else None})
    with_thesis = any(r["thesis_val_acc"] is not None for r in rows)
    caption = ("Mean ± 95% Student-t CI over the finished seeds (n). Accuracy at the epoch of best validation "
               "accuracy. " + (THESIS2_NOTE if with_thesis else "")
               + "Bits per edge summed over both layers' message elements (docs/bits.md). " + CODED_NOTE
               + framed_note(arms))
    return Table("table2_cora_levels", f"Table 2: {graph_name(arms)} accuracy by channel and message levels M",
                 caption, rows, _cora_markdown(False, with_thesis))


def table3(arms: list[Arm]) -> Optional[Table]:
    """Thesis Table 3: accuracy and bits by lambda and M, thesis values beside."""
    if not arms:
        return None
    keys = config_columns(arms, CORA_KEYS)
    rows = []
    for a in arms:
        ref = _thesis3_match(a)
        rows.append({**arm_row(a, keys), **summaries(a, CORA_METRICS),
                     "thesis_val_acc": float(ref["val_accuracy"]) if ref else None,
                     "thesis_bits_per_edge": float(ref["bits_per_edge"]) if ref else None})
    with_thesis = any(r["thesis_val_acc"] is not None for r in rows)
    caption = ("Mean ± 95% Student-t CI over the finished seeds (n). " + (THESIS3_NOTE if with_thesis else "")
               + CODED_NOTE + framed_note(arms))
    return Table("table3_cora_penalty", f"Table 3: {graph_name(arms)} accuracy and bits per edge by λ and M",
                 caption, rows, _cora_markdown(True, with_thesis))


__all__ = ["BASELINES", "CORA_KEYS", "CORA_METRICS", "THESIS2_CHANNEL", "THESIS_HIDDEN", "graph_name", "in_thesis_setting",
           "split_cora", "table2", "table3"]
