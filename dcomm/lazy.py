"""Names a package imports on first use (PEP 562), so importing the package stays light."""

from __future__ import annotations

import importlib
from typing import Any, Callable, Mapping


def lazy_names(package: str, home: Mapping[str, str]) -> Callable[[str], Any]:
    """A module ``__getattr__`` for ``package`` that imports each name of ``home`` (name -> the module
    that defines it) the first time it is asked for::

        __getattr__ = lazy_names(__name__, {"ChannelGAT": "dcomm.gnn.model"})
    """

    def __getattr__(name: str) -> Any:
        if name in home:
            return getattr(importlib.import_module(home[name]), name)
        raise AttributeError(f"module {package!r} has no attribute {name!r}")

    return __getattr__


__all__ = ["lazy_names"]
