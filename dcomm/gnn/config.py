"""The graph models' config groups (``conf/model/gat.yaml``, ``gcn.yaml``, ``sage.yaml``): light to import,
so registering them loads no PyG. Each config builds its model (:meth:`GATConfig.build`)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Mapping, Optional

from dcomm.bits.priors import PRIOR_KINDS
from dcomm.registry import register_config
from dcomm.validate import integer, number, one_of

if TYPE_CHECKING:
    from torch import nn

    from dcomm.channels import Channel
    from dcomm.link.faults import FaultConfig


def _irrelevant_codec_keys(values: Mapping[str, Any]) -> set[str]:
    """A rate prior equal to the coder's, and contexts without a side prior, change nothing (as before
    these keys existed)."""
    prior, rate_prior = values.get("prior"), values.get("rate_prior")
    drop = set() if rate_prior not in (None, prior) else {"rate_prior"}
    return drop if "side" in (prior, rate_prior) else drop | {"prior_contexts"}


def _check_codec(cfg: Any) -> None:
    """The range checks of the keys every graph model has (dropout, the transceiver, the priors)."""
    integer("model.hidden", cfg.hidden, 1)
    number("model.dropout", cfg.dropout, 0, 1, high_open=True)
    for key in ("sender_gain", "bias_gain", "receiver_gain"):
        number(f"model.{key}", getattr(cfg, key), 0, low_open=True)
    one_of("model.prior", cfg.prior, PRIOR_KINDS)
    one_of("model.rate_prior", cfg.rate_prior, PRIOR_KINDS, null=True)
    integer("model.prior_contexts", cfg.prior_contexts, 1)
    number("model.prior_decay", cfg.prior_decay, 0, 1, high_open=True)
    one_of("model.dither", cfg.dither, ("edge", "node"))


@dataclass(kw_only=True)
class LinkConfig:
    """The keys every graph model's config has: its width, dropout, the transceiver at each end of a link
    (:class:`~dcomm.gnn.links.ChannelLinks`) and the priors. Each model's config adds its own keys."""

    name: str
    hidden: int
    dropout: float
    dither: str
    sender_gain: float
    bias_gain: float
    bias_init: float
    receiver_gain: float
    receiver_offset: float
    prior: str = "factorized"
    prior_decay: float = 0.9
    prior_contexts: int = 8
    rate_prior: Optional[str] = None

    irrelevant_keys = staticmethod(_irrelevant_codec_keys)

    def __post_init__(self) -> None:
        _check_codec(self)


@register_config("model", "gat")
@dataclass(kw_only=True)
class GATConfig(LinkConfig):
    """Schema of ``conf/model/gat.yaml``."""

    heads: int
    out_heads: int

    def __post_init__(self) -> None:
        for key in ("hidden", "heads", "out_heads"):
            integer(f"model.{key}", getattr(self, key), 1)
        super().__post_init__()

    def build(self, in_channels: int, classes: int, channel: "Channel",
              faults: Optional["FaultConfig"] = None) -> "nn.Module":
        """The :class:`~dcomm.gnn.model.ChannelGAT` of this config, for ``in_channels`` features and ``classes``."""
        from dcomm.gnn.model import ChannelGAT

        return ChannelGAT(in_channels, classes, channel, self, faults)


@register_config("model", "gcn")
@dataclass(kw_only=True)
class GCNConfig(LinkConfig):
    """Schema of ``conf/model/gcn.yaml``."""

    def build(self, in_channels: int, classes: int, channel: "Channel",
              faults: Optional["FaultConfig"] = None) -> "nn.Module":
        """The :class:`~dcomm.gnn.model.ChannelGCN` of this config."""
        from dcomm.gnn.model import ChannelGCN

        return ChannelGCN(in_channels, classes, channel, self, faults)


@register_config("model", "sage")
@dataclass(kw_only=True)
class SAGEConfig(LinkConfig):
    """Schema of ``conf/model/sage.yaml``."""

    message_size: Optional[int]

    def __post_init__(self) -> None:
        integer("model.message_size", self.message_size, 1, null=True)
        super().__post_init__()
        for key in ("prior", "rate_prior"):
            if getattr(self, key) == "side":
                raise ValueError(f"model.{key}=side needs each receiver's own message, which model=sage does not "
                                 f"send (its mean has no self-loops); use factorized or dithered")

    def build(self, in_channels: int, classes: int, channel: "Channel",
              faults: Optional["FaultConfig"] = None) -> "nn.Module":
        """The :class:`~dcomm.gnn.model.ChannelSAGE` of this config."""
        from dcomm.gnn.model import ChannelSAGE

        return ChannelSAGE(in_channels, classes, channel, self, faults)


__all__ = ["GATConfig", "GCNConfig", "LinkConfig", "SAGEConfig"]
