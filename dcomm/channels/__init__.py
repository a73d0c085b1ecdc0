"""Channels: one registry key per channel, shared by module, YAML, schema and builder."""

from __future__ import annotations

from typing import Any

from dcomm.channels.base import Channel, Transmission, check_unit_interval
from dcomm.channels.bernoulli import BernoulliChannel, BernoulliChannelConfig
from dcomm.channels.discrete import DiscreteChannel, DiscreteChannelConfig
from dcomm.channels.gumbel import GumbelChannel, GumbelChannelConfig
from dcomm.channels.noise import SharedNoise
from dcomm.channels.real import NoneChannel, NoneChannelConfig, RealChannel, RealChannelConfig

CHANNELS: dict[str, tuple[type[Channel], type]] = {
    "real": (RealChannel, RealChannelConfig),
    "discrete": (DiscreteChannel, DiscreteChannelConfig),
    "bernoulli": (BernoulliChannel, BernoulliChannelConfig),
    "gumbel": (GumbelChannel, GumbelChannelConfig),
    "none": (NoneChannel, NoneChannelConfig),
}


def build_channel(cfg: Any) -> Channel:
    """Build a channel from its config dataclass (or any object with a ``name``)."""
    name = getattr(cfg, "name", None)
    if name not in CHANNELS:
        raise ValueError(f"channel.name must be one of {', '.join(CHANNELS)}; got {name!r}")
    cls, _ = CHANNELS[name]
    return cls.from_config(cfg)  # type: ignore[attr-defined]


__all__ = [
    "CHANNELS",
    "BernoulliChannel",
    "Channel",
    "DiscreteChannel",
    "GumbelChannel",
    "NoneChannel",
    "RealChannel",
    "SharedNoise",
    "Transmission",
    "build_channel",
    "check_unit_interval",
]
