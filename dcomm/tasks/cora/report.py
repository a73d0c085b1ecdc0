"""Cora's report page: thesis Tables 2 and 3 (:mod:`dcomm.tasks.cora.report_tables`), thesis Fig. 5 (training
curves at λ = 0) and the accuracy-against-bits Figs. 6 and 7 (:mod:`dcomm.tasks.cora.bits_figures`)."""

from __future__ import annotations

from pathlib import Path
from typing import Optional, Sequence

from dcomm.report.arms import Arm
from dcomm.report.figures import RAGGED_NOTE, Figure, curves
from dcomm.report.sections import Context
from dcomm.report.tables import Table
from dcomm.tasks.cora.bits_figures import fig6, fig_accounting
from dcomm.tasks.cora.report_tables import graph_name, in_thesis_setting, split_cora, table2, table3

#: dcomm-robustness on Cora: (score key, axis label, what was measured)
ROBUSTNESS = ("test_acc", "test accuracy",
              "faults on every link of both layers, under the evaluations' dither; test accuracy")


#: metrics of runs written before docs/bits.md: earlier name -> name now (None: the meaning changed)
LEGACY = {"entropy_bits_per_edge": None, "rate_bits_per_edge": None, "wire_bits_per_edge": "framed_bits_per_edge",
          "training_prior_bits_per_edge": "rate_bits_per_edge"}


def fig5(arms: Sequence[Arm], out: Path, styles: Optional[dict] = None) -> Optional[Figure]:
    """Thesis Fig. 5: training loss and validation accuracy against epoch, one band per arm."""
    path = curves(arms, "epoch", [("loss", "training loss"), ("val_acc", "validation accuracy")],
                  out / "fig5_cora_curves.png", f"{graph_name(list(arms))}: training loss and validation accuracy by M",
                  "epoch", styles)
    if path is None:
        return None
    return Figure(path, "Fig. 5: training curves by M (λ = 0)",
                  "Training loss (the optimized objective; cross-entropy at λ = 0, with dropout) and validation "
                  f"accuracy (eval mode, fixed dither draw) per epoch. {RAGGED_NOTE}")


def sections(arms: list[Arm], ctx: Context) -> tuple[list[Table], list[Figure]]:
    """Tables 2 and 3 (the arms split by :func:`split_cora`), then Figs. 5, 6 and 7."""
    t2_arms, t3_arms = split_cora(arms)
    tables = [t for t in (table2(t2_arms), table3(t3_arms)) if t is not None]
    lam0 = [a for a in arms if not a.lam]
    thesis = any(in_thesis_setting(a) for a in t3_arms)  # the thesis's Table 3 panel beside the GAT on Cora
    figures = [f for f in (fig5(lam0, ctx.out, ctx.styles), fig6(arms, ctx.sweeps, ctx.out, thesis, ctx.styles),
                           fig_accounting(arms, ctx.out, ctx.styles)) if f is not None]
    return tables, figures


__all__ = ["ROBUSTNESS", "fig5", "sections"]
