"""Atomic file writes and an append-as-you-go CSV, so an interrupted run leaves nothing torn."""

from __future__ import annotations

import csv
import json
import os
from pathlib import Path
from typing import Any


def write_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file and a rename."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "w") as f:
        f.write(text)
        f.flush()
        os.fsync(f.fileno())
    tmp.replace(path)


def write_json(path: Path, obj: Any) -> None:
    write_atomic(path, json.dumps(obj, indent=2, sort_keys=True) + "\n")


class CsvWriter:
    """A CSV whose rows are flushed as they are written (a killed run keeps every full row)."""

    def __init__(self, path: Path, fields: list[str]) -> None:
        self.path, self.fields = Path(path), fields

    def __enter__(self) -> "CsvWriter":
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._f = open(self.path, "w", newline="")
        self._w = csv.DictWriter(self._f, fieldnames=self.fields)
        self._w.writeheader()
        return self

    def write(self, **row: Any) -> None:
        self._w.writerow(row)
        self._f.flush()

    def __exit__(self, *exc: Any) -> None:
        self._f.close()
