"""Arm presets (``conf/arm/<name>.yaml``, or a plugin config folder's ``arm/<name>.yaml``): what each sets,
so that an arm made with ``arm=<name>`` can be named by the preset and what it changed."""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path
from typing import Any, Optional

import yaml

GROUP = "arm"  # the override that picks a preset: arm=<name>
CHOICES = ("channel", "model", "loss", "train", "env", "task")  # defaults-list groups whose choice is <group>.name


def _dirs() -> list[Path]:
    from dcomm.config import CONF_DIR
    from dcomm.registry import CONFIG_DIRS

    return [CONF_DIR, *CONFIG_DIRS]


@lru_cache(maxsize=None)
def preset(name: str) -> Optional[dict[str, Any]]:
    """The config a preset sets, nested as the effective config (``override /channel: discrete`` as
    ``{"channel": {"name": "discrete"}}``); None where no preset of that name is found."""
    for d in _dirs():
        path = d / GROUP / f"{name}.yaml"
        if path.is_file():
            doc = yaml.safe_load(path.read_text()) or {}
            out: dict[str, Any] = {}
            for entry in doc.get("defaults") or []:
                if isinstance(entry, dict):
                    for key, value in entry.items():
                        group = key.replace("override", "").strip().strip("/")
                        if group in CHOICES and isinstance(value, str):
                            out[group] = {"name": value}
            for key, value in doc.items():
                if key == "defaults":
                    continue
                if isinstance(value, dict) and isinstance(out.get(key), dict):
                    out[key] = {**out[key], **value}
                else:
                    out[key] = value
            return out
    return None


__all__ = ["GROUP", "preset"]
