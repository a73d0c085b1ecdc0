"""Tasks: one package per task (``dcomm/tasks/<name>/``), registered in :data:`dcomm.registry.TASKS`
under the name of its ``conf/task/<name>.yaml``; the protocol is :class:`dcomm.tasks.base.Task`."""

from dcomm.tasks.base import Objects, Task

__all__ = ["Objects", "Task"]
