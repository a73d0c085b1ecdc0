"""Cora: a GAT whose neighbours exchange only channel messages; accuracy against bits per edge.

Importing the package registers the task's configs and, by path, its Task class (imported when a run
builds it); the other names are imported on first use."""

from __future__ import annotations

from dcomm.lazy import lazy_names
from dcomm.tasks.cora.config import CoraTaskConfig, CoraTrainConfig
import dcomm.gnn.config  # noqa: F401  (registers model=gat, gcn, sage)
from dcomm.registry import TASKS

TASKS.register_lazy("cora", CoraTaskConfig, "dcomm.tasks.cora.task:CoraTask")

_HOME = {
    **dict.fromkeys(("EVAL_SEED", "CoraTask", "EarlyStopping", "EvalResult", "evaluate", "measure_bits", "train_epoch"),
                    "dcomm.tasks.cora.task"),
}
__all__ = ["CoraTask", "CoraTaskConfig", "CoraTrainConfig", "EVAL_SEED", "EarlyStopping", "EvalResult", "evaluate",
           "measure_bits", "train_epoch"]

__getattr__ = lazy_names(__name__, _HOME)
