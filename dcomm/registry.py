"""Registries: one style for every pluggable component (channels, tasks, loggers, and their config groups).

A component is a class plus its config dataclass, registered under one short name that is also its
YAML option (``conf/<group>/<name>.yaml``) and its schema (``<group>/<name>_schema`` in Hydra's
ConfigStore)::

    from dcomm.registry import CHANNELS

    @dataclass
    class MyChannelConfig:
        name: str = "mine"
        levels: int = 4

    @CHANNELS.register("mine", MyChannelConfig)
    class MyChannel(Channel): ...

A group that has only configs (``train``, ``loss``, ``model``, ``env``) uses :func:`register_config`.
A component outside ``dcomm`` is found through :func:`load_plugins`: modules named in the
``DCOMM_PLUGINS`` environment variable (comma separated) or in the ``dcomm.plugins`` entry-point
group are imported before any config is composed. A plugin whose config dataclass has a default for
every field needs no YAML file: :func:`dcomm.config.register_schemas` stores it as the option itself;
one with YAML files (a task selecting its groups) points at their folder with :func:`add_config_dir`.
"""

from __future__ import annotations

import importlib
import importlib.metadata as metadata
import os
import sys
from pathlib import Path
from dataclasses import dataclass, field
from typing import Any, Callable, Generic, Iterator, TypeVar

T = TypeVar("T")
PLUGINS_ENV = "DCOMM_PLUGINS"
ENTRY_POINTS = "dcomm.plugins"


class Entry(Generic[T]):
    """One registered option: its name, class (None for a config-only option) and config dataclass.

    A class may be registered by its dotted path (``"pkg.module:Class"``, :meth:`Registry.register_lazy`):
    it is imported the first time :attr:`cls` is read, so a process imports only the components it uses
    (a Cora run never imports the RL stack, a grid agent never imports PyG)."""

    def __init__(self, name: str, cls: type[T] | None, config: type, path: str | None = None) -> None:
        self.name, self._cls, self.config, self.path = name, cls, config, path

    @property
    def cls(self) -> type[T] | None:
        if self._cls is None and self.path:
            module, _, attr = self.path.partition(":")
            loaded = importlib.import_module(module)  # its @register fills this entry
            if self._cls is None:
                self._cls = getattr(loaded, attr)
        return self._cls

    def __repr__(self) -> str:
        return f"Entry({self.name!r}, {self._cls or self.path!r}, {self.config.__qualname__})"


@dataclass
class Registry(Generic[T]):
    """The options of one config group, by name."""

    group: str
    entries: dict[str, Entry[T]] = field(default_factory=dict)

    def register(self, name: str, config: type) -> Callable[[type[T]], type[T]]:
        """Class decorator: register the class under ``name`` with its config dataclass."""

        def deco(cls: type[T]) -> type[T]:
            self.add(name, cls, config)
            return cls

        return deco

    def register_lazy(self, name: str, config: type, path: str) -> None:
        """Register the class at ``path`` (``"pkg.module:Class"``) under ``name`` without importing it;
        the module's own :meth:`register` fills the entry when it is imported."""
        old = self.entries.get(name)
        if old is not None and (old.path != path or old.config is not config):
            raise ValueError(f"{self.group} {name!r} is registered already (by {old.path or old.config.__module__})")
        if old is None:
            self.entries[name] = Entry(name, None, config, path)

    def add(self, name: str, cls: type[T] | None, config: type) -> None:
        old = self.entries.get(name)
        if old is not None and old.path and old._cls is None and cls is not None and old.config is config \
                and old.path == f"{cls.__module__}:{cls.__qualname__}":
            old._cls = cls  # the lazy entry's class, now imported
        elif old is not None and (old.cls, old.config) != (cls, config):
            owner = old.cls or old.config
            raise ValueError(f"{self.group} {name!r} is registered already (by {owner.__module__}.{owner.__qualname__})")
        else:
            self.entries[name] = Entry(name, cls, config)
        if cls is not None:
            cls.registry_name = name  # type: ignore[attr-defined]

    def __contains__(self, name: object) -> bool:
        return name in self.entries

    def __iter__(self) -> Iterator[str]:
        return iter(self.entries)

    def __getitem__(self, name: str) -> Entry[T]:
        if name not in self.entries:
            raise ValueError(f"{self.group}.name must be one of {', '.join(self.entries)}; got {name!r}")
        return self.entries[name]

    def names(self) -> list[str]:
        return list(self.entries)

    def build(self, cfg: Any, *args: Any, **kwargs: Any) -> T:
        """The class registered under ``cfg.name``, built by its ``from_config(cfg, ...)``."""
        entry = self[getattr(cfg, "name", None)]
        if entry.cls is None:
            raise ValueError(f"{self.group} {entry.name!r} is a config, not a component")
        return entry.cls.from_config(cfg, *args, **kwargs)  # type: ignore[attr-defined]


REGISTRIES: dict[str, Registry[Any]] = {}


def registry(group: str) -> Registry[Any]:
    """The registry of config group ``group`` (created on first use)."""
    if group not in REGISTRIES:
        REGISTRIES[group] = Registry(group)
    return REGISTRIES[group]


def register_config(group: str, name: str) -> Callable[[type], type]:
    """Dataclass decorator for a config-only option (``train``, ``loss``, ``model``, ``env``)."""

    def deco(config: type) -> type:
        registry(group).add(name, None, config)
        return config

    return deco


CONFIG_DIRS: list[Path] = []  # plugins' YAML folders (<dir>/<group>/<name>.yaml), see add_config_dir


def add_config_dir(path: str | Path) -> None:
    """Make the YAML options under ``path`` (``<group>/<name>.yaml``, as in ``conf/``) selectable,
    e.g. a plugin task's ``task/<name>.yaml``; call it at the plugin's import."""
    path = Path(path).resolve()
    if not path.is_dir():
        raise ValueError(f"config dir {path} does not exist")
    if path not in CONFIG_DIRS:
        CONFIG_DIRS.append(path)


CHANNELS: Registry[Any] = registry("channel")
TASKS: Registry[Any] = registry("task")
LOGGERS: Registry[Any] = registry("logger")

# Modules whose import registers the built-in components.
BUILTIN = ("dcomm.channels", "dcomm.losses", "dcomm.link.faults", "dcomm.tracking", "dcomm.tasks.cora", "dcomm.tasks.gridnav", "dcomm.tasks.vmas")
_loaded: set[str] = set()
_entry_points: dict[tuple, list[str]] = {}  # the last reading of the entry points, by what it was read from


def _mtime(folder: str) -> int | None:
    try:
        return os.stat(folder or ".").st_mtime_ns
    except OSError:
        return None


def _entry_point_modules() -> list[str]:
    """The modules of the ``dcomm.plugins`` entry points. Reading them opens every installed package's
    metadata (milliseconds), and a report or a sweep's pre-flight asks thousands of times: read again only
    when ``sys.path`` or the modification time of one of its folders changes (a package installed or removed)."""
    key = tuple((p, _mtime(p)) for p in sys.path)
    if key not in _entry_points:
        _entry_points.clear()
        _entry_points[key] = [ep.value for ep in metadata.entry_points(group=ENTRY_POINTS)]
    return list(_entry_points[key])


def load_plugins() -> list[str]:
    """Import the built-in components and every plugin module (``DCOMM_PLUGINS``, entry points)."""
    names = list(BUILTIN)
    names += [m.strip() for m in os.environ.get(PLUGINS_ENV, "").split(",") if m.strip()]
    names += _entry_point_modules()
    for name in names:
        if name not in _loaded:
            try:
                importlib.import_module(name)
            except ImportError as exc:
                if name in BUILTIN:
                    raise
                raise ImportError(f"dcomm plugin {name!r} ({PLUGINS_ENV} or entry point): {exc}") from exc
            _loaded.add(name)
    return names


__all__ = ["CHANNELS", "CONFIG_DIRS", "LOGGERS", "PLUGINS_ENV", "REGISTRIES", "TASKS", "Entry", "Registry", "add_config_dir",
           "load_plugins", "register_config", "registry"]
