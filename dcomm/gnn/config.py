"""The GAT's config group (``conf/model/gat.yaml``): light to import, so registering it loads no PyG."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping, Optional

from dcomm.bits.priors import PRIOR_KINDS
from dcomm.registry import register_config
from dcomm.validate import integer, number, one_of


@register_config("model", "gat")
@dataclass
class GATConfig:
    """Schema of ``conf/model/gat.yaml``."""

    name: str
    hidden: int
    heads: int
    out_heads: int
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

    @staticmethod
    def irrelevant_keys(values: Mapping[str, Any]) -> set[str]:
        """A rate prior equal to the coder's, and contexts without a side prior, change nothing (as before
        these keys existed)."""
        prior, rate_prior = values.get("prior"), values.get("rate_prior")
        drop = set() if rate_prior not in (None, prior) else {"rate_prior"}
        return drop if "side" in (prior, rate_prior) else drop | {"prior_contexts"}

    def __post_init__(self) -> None:
        for key in ("hidden", "heads", "out_heads"):
            integer(f"model.{key}", getattr(self, key), 1)
        number("model.dropout", self.dropout, 0, 1, high_open=True)
        for key in ("sender_gain", "bias_gain", "receiver_gain"):
            number(f"model.{key}", getattr(self, key), 0, low_open=True)
        one_of("model.prior", self.prior, PRIOR_KINDS)
        one_of("model.rate_prior", self.rate_prior, PRIOR_KINDS, null=True)
        integer("model.prior_contexts", self.prior_contexts, 1)
        number("model.prior_decay", self.prior_decay, 0, 1, high_open=True)
        one_of("model.dither", self.dither, ("edge", "node"))


__all__ = ["GATConfig"]
