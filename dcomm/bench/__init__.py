"""Benchmarks (``make bench``): each prints a ratio against a baseline measured in the same run."""

from __future__ import annotations

from dcomm.config import compose_objects

__all__ = ["compose_objects"]
