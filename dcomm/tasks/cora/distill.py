"""Distillation: a trained teacher's soft predictions on every node, trained once and cached.

A teacher is the graph task run ``dcomm <teacher.overrides> seed=S`` on the student's own task and data
groups; training it here gives what that run selects (the model of best validation accuracy), bit for
bit, and leaves the global random state as it was. Its logits are cached under
``<data.root>/teachers/<key>.pt``, the key being the teacher's effective config and seed, so a sweep
trains each teacher once.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Optional

import torch
import torch.nn.functional as F
from torch import Tensor

from dcomm.config import compose_objects, effective_config
from dcomm.tasks.base import Objects

SEED_STRIDE = 1000  # teacher i of an ensemble trains with seed S + i * SEED_STRIDE
CACHE_FORMAT = 1


def teacher_objects(objs: Objects, seed: int, student_seed: Optional[int] = None) -> Objects:
    """The teacher's config objects: ``teacher.overrides`` on the defaults, the student's task and data.
    A random split seeded by the run (``task.split.seed=null``) is the student's: drawn with
    ``student_seed``, so no teacher of an ensemble has trained on the student's test nodes."""
    teacher = objs["teacher"]
    out = compose_objects([*teacher.overrides, f"seed={seed}"])
    task, split = objs["task"], getattr(objs["task"], "split", None)
    if student_seed is not None and split is not None and split.kind == "random" and split.seed is None:
        task = dataclasses.replace(task, split=dataclasses.replace(split, seed=student_seed))
    out["task"], out["data"] = task, objs["data"]
    out.pop("teacher", None)
    return out


def cache_key(objs: Objects, seed: int) -> str:
    """A digest of what the teacher's predictions depend on: its effective config and seed."""
    groups = {g: dataclasses.asdict(o) if dataclasses.is_dataclass(o) else dict(o)
              for g, o in objs.items() if g not in ("data", "logger")}
    blob = json.dumps({"format": CACHE_FORMAT, "seed": seed, "config": effective_config(groups)},
                      sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()[:20]


Trainer = Callable[[Objects, int], dict[str, Any]]


def teacher_logits(objs: Objects, seed: int, train: Trainer) -> dict[str, Any]:
    """``train(objs, seed)`` (the run's selected model: ``{"logits", "val_acc", "test_acc", ...}``, the
    global random state left as it was), or its cached result."""
    root = Path(objs["data"].root) / "teachers"
    path = root / f"{cache_key(objs, seed)}.pt"
    if path.is_file():
        return torch.load(path, weights_only=True)
    out = train(objs, seed)
    root.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(f".{os.getpid()}.tmp")
    torch.save(out, tmp)
    os.replace(tmp, path)  # atomic: parallel jobs training the same teacher write the same file
    return out


def teacher_probs(objs: Objects, seed: int, train: Trainer) -> Tensor:
    """The distillation target ``(N, classes)``: the ensemble's mean softmax at ``teacher.temperature``."""
    cfg = objs["teacher"]
    seeds = [seed + i * SEED_STRIDE for i in range(cfg.ensemble)]
    probs = [F.softmax(teacher_logits(teacher_objects(objs, s, seed), s, train)["logits"] / cfg.temperature, dim=-1)
             for s in seeds]
    return torch.stack(probs).mean(0)


@dataclass
class Distillation:
    """The distillation term: ``weight * distill_loss(logits, target, temperature)`` over every node."""

    target: Tensor  # (N, classes): the teacher's probabilities at the temperature
    weight: float
    temperature: float

    def __call__(self, logits: Tensor) -> Tensor:
        return distill_loss(logits, self.target, self.temperature)


def distill_loss(logits: Tensor, target: Tensor, temperature: float) -> Tensor:
    r"""``T^2 * KL(target || softmax(logits / T))``, averaged over nodes (Hinton et al., 2015: the
    ``T^2`` keeps the gradient's scale independent of ``T``). Shapes: ``(N, C)``, ``(N, C)`` -> ``()``."""
    log_q = F.log_softmax(logits / temperature, dim=-1)
    return temperature ** 2 * F.kl_div(log_q, target, reduction="batchmean")


__all__ = ["Distillation", "SEED_STRIDE", "Trainer", "cache_key", "distill_loss", "teacher_logits", "teacher_objects",
           "teacher_probs"]
