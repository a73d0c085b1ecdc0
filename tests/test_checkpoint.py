"""Checkpoints (``dcomm.checkpoint``): atomic writes that never leave a torn file, the version and kind
check, every generator a run draws from, the checkpoint cadence."""

from __future__ import annotations

import os
import random

import numpy as np
import pytest
import torch

import dcomm.checkpoint as checkpoint


def _fail(*args, **kwargs):
    raise OSError("disk full (simulated)")


def test_interrupted_checkpoint_writes_leave_the_old_file_intact(tmp_path, monkeypatch):
    ckpt = tmp_path / checkpoint.CHECKPOINT
    checkpoint.save_checkpoint(ckpt, {"kind": "cora", "task": {"epoch": 5}, "w": torch.arange(4.0)})
    before = ckpt.read_bytes()

    monkeypatch.setattr(os, "replace", _fail)  # the rename step fails
    with pytest.raises(OSError, match="simulated"):
        checkpoint.save_checkpoint(ckpt, {"kind": "cora", "task": {"epoch": 10}, "w": torch.zeros(4)})
    monkeypatch.undo()

    def torn_save(obj, f, *args, **kwargs):  # the write itself dies half-way
        f.write(b"PK\x03\x04 half a checkpoint")
        raise KeyboardInterrupt

    monkeypatch.setattr(checkpoint.torch, "save", torn_save)
    with pytest.raises(KeyboardInterrupt):
        checkpoint.save_checkpoint(ckpt, {"kind": "cora", "task": {"epoch": 15}})
    monkeypatch.undo()
    monkeypatch.setattr(checkpoint.os, "fsync", lambda fd: _fail())  # the flush to disk fails
    with pytest.raises(OSError, match="simulated"):
        checkpoint.save_checkpoint(ckpt, {"kind": "cora", "task": {"epoch": 15}})
    monkeypatch.undo()

    assert ckpt.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == [checkpoint.CHECKPOINT]  # no temporaries
    state = checkpoint.load_checkpoint(ckpt, "cora")
    assert state["task"]["epoch"] == 5 and state["version"] == checkpoint.VERSION == 2
    with pytest.raises(checkpoint.CheckpointError, match="not a version-2 gridnav checkpoint"):
        checkpoint.load_checkpoint(ckpt, "gridnav")


def test_load_refuses_other_versions_and_unreadable_files(tmp_path):
    old = tmp_path / "old.pt"
    torch.save({"version": 1, "kind": "cora", "epoch": 3}, old)  # a version-1 checkpoint (before the redesign)
    with pytest.raises(checkpoint.CheckpointError, match=r"not a version-2 cora checkpoint \(found 'cora'\)"):
        checkpoint.load_checkpoint(old, "cora")
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"not a checkpoint")
    with pytest.raises(checkpoint.CheckpointError, match="unreadable checkpoint"):
        checkpoint.load_checkpoint(junk, "cora")
    torch.save([1, 2], tmp_path / "list.pt")
    with pytest.raises(checkpoint.CheckpointError, match="found 'list'"):
        checkpoint.load_checkpoint(tmp_path / "list.pt", "cora")
    with pytest.raises(checkpoint.CheckpointError, match="unreadable"):
        checkpoint.load_checkpoint(tmp_path / "missing.pt", "cora")


def test_rng_state_restores_torch_python_and_numpy():
    torch.manual_seed(1), random.seed(1), np.random.seed(1)
    state = checkpoint.rng_state()
    first = (torch.rand(3), random.random(), np.random.rand())
    torch.rand(5), random.random(), np.random.rand()
    checkpoint.set_rng_state(state)
    again = (torch.rand(3), random.random(), np.random.rand())
    assert torch.equal(first[0], again[0]) and first[1:] == again[1:]


def test_every_counts_checkpoint_points():
    assert [n for n in range(1, 13) if checkpoint.Every(4).due(n)] == [4, 8, 12]
    assert not any(checkpoint.Every(0).due(n) for n in range(1, 100))
