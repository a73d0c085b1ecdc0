"""Graph neural networks whose nodes communicate only through a channel.

The names are imported on first use (PEP 562): ``dcomm.gnn.config`` registers the models' configs without
importing PyG."""

from __future__ import annotations

from dcomm.lazy import lazy_names

_HOME = {"ChannelGATConv": "dcomm.gnn.conv", "ChannelGCNConv": "dcomm.gnn.gcn", "ChannelSAGEConv": "dcomm.gnn.sage",
         "ChannelLinks": "dcomm.gnn.links", "EdgeMessages": "dcomm.gnn.links",
         **dict.fromkeys(("ChannelGAT", "ChannelGCN", "ChannelGNN", "ChannelSAGE"), "dcomm.gnn.model"),
         **dict.fromkeys(("GATConfig", "GCNConfig", "SAGEConfig"), "dcomm.gnn.config")}
__all__ = sorted(_HOME)

__getattr__ = lazy_names(__name__, _HOME)
