"""Atomic files (``dcomm.io``): a failed write keeps the old file and leaves no temporary; the CSV that a
resumed run continues."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

import dcomm.io as io
from dcomm.io import CsvWriter, write_json


def _fail(*args, **kwargs):
    raise OSError("disk full (simulated)")


def test_interrupted_writes_leave_the_old_file_intact(tmp_path, monkeypatch):
    metrics = tmp_path / "metrics.json"
    write_json(metrics, {"val_acc": 0.5})
    before = metrics.read_bytes()
    assert json.loads(before) == {"val_acc": 0.5}

    monkeypatch.setattr(os, "replace", _fail)  # the rename step fails
    monkeypatch.setattr(Path, "replace", _fail)
    with pytest.raises(OSError, match="simulated"):
        write_json(metrics, {"val_acc": 0.9})
    monkeypatch.undo()
    monkeypatch.setattr(io.os, "fsync", lambda fd: _fail())
    with pytest.raises(OSError, match="simulated"):
        write_json(metrics, {"val_acc": 0.9})
    monkeypatch.undo()

    assert metrics.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["metrics.json"]  # no temporaries


def test_csv_continues_from_the_checkpoint_rows(tmp_path):
    path = tmp_path / "train.csv"
    with CsvWriter(path, ["epoch", "x"]) as w:
        for i in range(1, 6):
            w.write(epoch=i, x=i / 3)
    with CsvWriter(path, ["epoch", "x"], keep_rows=3) as w:
        w.write(epoch=4, x=-1.0)
    assert path.read_bytes() == ("epoch,x\r\n" + "".join(f"{i},{i / 3}\r\n" for i in range(1, 4)) + "4,-1.0\r\n").encode()
    with pytest.raises(ValueError, match="header is not epoch,y"):
        CsvWriter(path, ["epoch", "y"], keep_rows=1).__enter__()
    with pytest.raises(ValueError, match="has 4 rows, the checkpoint expects 9"):
        CsvWriter(path, ["epoch", "x"], keep_rows=9).__enter__()


def test_write_json_is_sorted_and_creates_the_folder(tmp_path):
    write_json(tmp_path / "a" / "b.json", {"z": 1, "a": [1.5, None]})
    assert (tmp_path / "a" / "b.json").read_text() == '{\n  "a": [\n    1.5,\n    null\n  ],\n  "z": 1\n}\n'
