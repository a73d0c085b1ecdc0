"""Graph neural networks whose nodes communicate only through a channel.

The names are imported on first use (PEP 562): ``dcomm.gnn.config`` registers the GAT's config without
importing PyG."""

from __future__ import annotations

import importlib
from typing import Any

_HOME = {"ChannelGATConv": "dcomm.gnn.conv", "EdgeMessages": "dcomm.gnn.conv", "ChannelGAT": "dcomm.gnn.model",
         "GATConfig": "dcomm.gnn.config"}
__all__ = sorted(_HOME)


def __getattr__(name: str) -> Any:
    if name in _HOME:
        return getattr(importlib.import_module(_HOME[name]), name)
    raise AttributeError(f"module 'dcomm.gnn' has no attribute {name!r}")
