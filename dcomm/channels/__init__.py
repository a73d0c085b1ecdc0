"""Channels: one registry key per channel (:data:`dcomm.registry.CHANNELS`), shared by module, YAML,
schema and builder. Importing this package registers the built-in ones."""

from __future__ import annotations

from typing import Any

from dcomm.channels.base import (Channel, RealValued, SymbolChannel, Transmission, check_unit_interval, check_wire_methods,
                                 straight_through)
from dcomm.channels.bernoulli import BernoulliChannel, BernoulliChannelConfig
from dcomm.channels.discrete import DiscreteChannel, DiscreteChannelConfig
from dcomm.channels.gumbel import GumbelChannel, GumbelChannelConfig
from dcomm.channels.noise import SharedNoise
from dcomm.channels.real import NoneChannel, NoneChannelConfig, RealChannel, RealChannelConfig
from dcomm.registry import CHANNELS


def build_channel(cfg: Any) -> Channel:
    """Build the channel registered under ``cfg.name`` from its config dataclass (its class must say
    how its messages cross the wire: :func:`~dcomm.channels.base.check_wire_methods`)."""
    entry = CHANNELS[getattr(cfg, "name", None)]
    if entry.cls is not None:
        check_wire_methods(entry.cls)
    return CHANNELS.build(cfg)


__all__ = [
    "CHANNELS",
    "BernoulliChannel",
    "BernoulliChannelConfig",
    "Channel",
    "DiscreteChannel",
    "DiscreteChannelConfig",
    "GumbelChannel",
    "GumbelChannelConfig",
    "NoneChannel",
    "NoneChannelConfig",
    "RealChannel",
    "RealChannelConfig",
    "RealValued",
    "SharedNoise",
    "SymbolChannel",
    "Transmission",
    "build_channel",
    "check_unit_interval",
    "check_wire_methods",
    "straight_through",
]
