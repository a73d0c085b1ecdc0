"""Graph neural networks whose nodes communicate only through a channel."""

from dcomm.gnn.conv import ChannelGATConv, EdgeMessages
from dcomm.gnn.model import ChannelGAT, GATConfig

__all__ = ["ChannelGAT", "ChannelGATConv", "EdgeMessages", "GATConfig"]
