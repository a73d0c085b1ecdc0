"""Checkpoints: atomic ``checkpoint.pt`` files with model, optimizer and every RNG a run uses.

A checkpoint is one ``torch.save`` dict written to a temporary file, flushed to disk and renamed
over the old one, so a run killed at any instant leaves either the previous checkpoint or the new
one, never a torn file. :func:`rng_state` / :func:`set_rng_state` capture torch's global generator
(and Python's and NumPy's, which cost nothing to keep); tasks add their own generators (the
grid env's) and counters through :meth:`dcomm.tasks.base.Task.state_dict`.
"""

from __future__ import annotations

import os
import random
from pathlib import Path
from typing import Any

import numpy as np
import torch


CHECKPOINT = "checkpoint.pt"
MODEL_FILE = "model.pt"  # a finished run's final model (load it with load_checkpoint(path, kind))
VERSION = 2  # 2: one layout for every task (dcomm.runner: "task", "rng", "tracker", "rows", "seconds")


class CheckpointError(ValueError):
    """A checkpoint that cannot be used (unreadable, or written by another kind of run)."""


def save_checkpoint(path: Path, state: dict[str, Any]) -> None:
    """Write ``state`` to ``path`` through ``.<name>.tmp``, fsync and a rename (atomic on POSIX)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    try:
        with open(tmp, "wb") as f:
            torch.save({"version": VERSION, **state}, f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def load_checkpoint(path: Path, kind: str) -> dict[str, Any]:
    """Read a checkpoint written by :func:`save_checkpoint` for a run of ``kind`` (the task name).

    Checkpoints hold TensorDicts and Python objects, so they are unpickled in full
    (``weights_only=False``): load only checkpoints that dcomm wrote.
    """
    try:
        state = torch.load(Path(path), map_location="cpu", weights_only=False)
    except Exception as exc:
        raise CheckpointError(f"{path}: unreadable checkpoint ({type(exc).__name__}: {exc})") from exc
    if not isinstance(state, dict) or state.get("version") != VERSION or state.get("kind") != kind:
        found = state.get("kind") if isinstance(state, dict) else type(state).__name__
        raise CheckpointError(f"{path}: not a version-{VERSION} {kind} checkpoint (found {found!r})")
    return state


def rng_state() -> dict[str, Any]:
    """States of torch's global CPU generator (plus CUDA's when present), Python's and NumPy's."""
    state = {"torch": torch.get_rng_state(), "python": random.getstate(), "numpy": np.random.get_state()}
    if torch.cuda.is_available() and torch.cuda.is_initialized():
        state["cuda"] = torch.cuda.get_rng_state_all()
    return state


def set_rng_state(state: dict[str, Any]) -> None:
    """Restore what :func:`rng_state` captured."""
    torch.set_rng_state(state["torch"])
    random.setstate(state["python"])
    np.random.set_state(state["numpy"])
    if "cuda" in state and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])


class Every:
    """``due(n)``: whether counter value ``n`` (epochs, updates) is a checkpoint point; 0 is never."""

    def __init__(self, every: int) -> None:
        self.every = int(every)

    def due(self, n: int) -> bool:
        return self.every > 0 and n % self.every == 0


__all__ = ["CHECKPOINT", "MODEL_FILE", "CheckpointError", "Every", "load_checkpoint", "rng_state", "save_checkpoint",
           "set_rng_state"]
