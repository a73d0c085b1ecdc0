"""Cora: a GAT whose neighbours exchange only channel messages; accuracy against bits per edge."""

from dcomm.tasks.cora.config import CoraTaskConfig, CoraTrainConfig
from dcomm.tasks.cora.task import EVAL_SEED, CoraTask, EarlyStopping, EvalResult, evaluate, measure_bits, train_epoch

__all__ = ["EVAL_SEED", "CoraTask", "CoraTaskConfig", "CoraTrainConfig", "EarlyStopping", "EvalResult", "evaluate",
           "measure_bits", "train_epoch"]
