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
    try:
        with open(tmp, "w") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        tmp.replace(path)
    except BaseException:  # the old file stays as it was; no half-written temporary is left
        tmp.unlink(missing_ok=True)
        raise


def write_json(path: Path, obj: Any) -> None:
    write_atomic(path, json.dumps(obj, indent=2, sort_keys=True) + "\n")


class CsvWriter:
    """A CSV whose rows are flushed as they are written (a killed run keeps every full row).

    ``keep_rows=n`` continues an existing file instead (a resumed run): its header and first ``n``
    data rows are kept (rewritten atomically, so rows written after the checkpoint go away) and
    new rows are appended.
    """

    def __init__(self, path: Path, fields: list[str], keep_rows: int | None = None) -> None:
        self.path, self.fields, self.keep_rows = Path(path), fields, keep_rows

    def __enter__(self) -> "CsvWriter":
        self.path.parent.mkdir(parents=True, exist_ok=True)
        if self.keep_rows is None:
            self._f = open(self.path, "w", newline="")
            self._w = csv.DictWriter(self._f, fieldnames=self.fields)
            self._w.writeheader()
            return self
        with open(self.path, newline="") if self.path.exists() else open(os.devnull) as f:
            lines = f.read().splitlines(keepends=True)  # row ends as written (\r\n)
        if not lines or next(csv.reader(lines[:1])) != self.fields:
            raise ValueError(f"{self.path}: cannot continue, header is not {','.join(self.fields)}")
        if len(lines) - 1 < self.keep_rows:
            raise ValueError(f"{self.path}: has {len(lines) - 1} rows, the checkpoint expects {self.keep_rows}")
        write_atomic(self.path, "".join(lines[: self.keep_rows + 1]))
        self._f = open(self.path, "a", newline="")
        self._w = csv.DictWriter(self._f, fieldnames=self.fields)
        return self

    def write(self, **row: Any) -> None:
        self._w.writerow(row)
        self._f.flush()

    def __exit__(self, *exc: Any) -> None:
        self._f.close()
