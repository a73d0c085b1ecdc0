"""Composing ``dcomm``'s config as the command line does, for tests and their helper modules
(``tests/`` is on ``sys.path``; the ``compose`` fixtures of ``conftest.py`` use it).

A composition costs Hydra about half a second and many tests compose the same overrides, so each
result is kept and a deep copy handed out. The key holds everything else a composition reads: the
plugins (``DCOMM_PLUGINS``, the registries' entries, the plugins' config folders and their files'
times) and, for Hydra's own node, the working directory. A command line with ``hydra.searchpath``
(a test's own config folder, whose files it may rewrite) is composed afresh every time.
"""

from __future__ import annotations

import copy
import os
from typing import Any

_CACHE: dict[tuple, Any] = {}


def _state(hydra: bool) -> tuple:
    from dcomm import registry

    folders = tuple((str(path), tuple(sorted((str(p), p.stat().st_mtime_ns) for p in path.glob("*/*.yaml"))))
                    for path in registry.CONFIG_DIRS)
    entries = tuple((group, tuple(reg.entries)) for group, reg in sorted(registry.REGISTRIES.items()))
    return (os.environ.get(registry.PLUGINS_ENV), folders, entries, os.getcwd() if hydra else None)


def _compose(overrides: tuple[str, ...], hydra: bool):
    from hydra import compose, initialize_config_dir

    from dcomm.config import CONF_DIR, register_schemas

    register_schemas()
    with initialize_config_dir(str(CONF_DIR), version_base="1.3"):
        return compose("config", overrides=list(overrides), return_hydra_config=hydra)


def compose_config(*overrides: str, hydra: bool = False):
    """The config ``dcomm`` composes for ``overrides`` (Hydra's own node too with ``hydra=True``)."""
    if any(o.lstrip("+~").startswith("hydra.searchpath") for o in overrides):
        return _compose(overrides, hydra)
    from dcomm.config import register_schemas

    register_schemas()  # loads the plugins the key reads
    key = (overrides, hydra, _state(hydra))
    if key not in _CACHE:
        _CACHE[key] = _compose(overrides, hydra)
    return copy.deepcopy(_CACHE[key])
