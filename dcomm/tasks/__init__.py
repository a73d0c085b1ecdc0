"""Tasks: one registry key per task (``conf/task/<name>.yaml``)."""

from __future__ import annotations

from typing import Any, Callable

TASKS: dict[str, str] = {"cora": "dcomm.tasks.cora:run", "gridnav": "dcomm.tasks.gridnav:run"}


def get_task(name: str) -> Callable[..., dict[str, Any]]:
    """The ``run(objects, out_dir)`` function of task ``name``."""
    import importlib

    if name not in TASKS:
        raise ValueError(f"task.name must be one of {', '.join(TASKS)}; got {name!r}")
    module, fn = TASKS[name].split(":")
    return getattr(importlib.import_module(module), fn)
