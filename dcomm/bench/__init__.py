"""Benchmarks (``make bench``): each prints a ratio against a baseline measured in the same run."""

from __future__ import annotations

from typing import Any


def compose_objects(overrides: list[str]) -> dict[str, Any]:
    """The objects of ``dcomm <overrides>`` (defaults live once, in the YAML; no run is started)."""
    from hydra import compose, initialize_config_dir

    from dcomm.cli import CONF_DIR
    from dcomm.config import register_schemas, to_objects

    register_schemas()
    with initialize_config_dir(str(CONF_DIR), version_base="1.3"):
        return to_objects(compose("config", overrides=overrides))
