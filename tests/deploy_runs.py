"""Tiny trained runs for the execution tests (``tests/`` is on ``sys.path``): grid, VMAS and Cora."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Callable

import pytest
from omegaconf import OmegaConf

from composing import compose_config
from dcomm.config import to_objects
from dcomm.runner import run

GRID = ["task=gridnav", "env.size=4", "env.num_envs=8", "env.max_steps=10", "train.steps_per_update=4",
        "train.env_steps=256", "train.eval_every=64", "train.threads=1", "model.message_size=4", "logger=csv"]
VMAS = ["task=vmas", "env.num_envs=8", "env.max_steps=6", "train.steps_per_update=3", "train.env_steps=96",
        "train.eval_every=48", "train.threads=1", "model.hidden=16", "model.critic_hidden=16",
        "model.message_size=3", "logger=csv"]
CORA = ["task=cora", "train.epochs=8", "train.threads=1", "logger=csv"]
GAT_HEADS = ["model.heads=2"]  # a 2-head GAT: the checks do not depend on the head count (not for model=gcn|sage)


def _runs(tmp_path_factory, base: Callable[[tuple[str, ...]], list[str]], seed: int) -> Callable[..., Path]:
    """``make(*overrides)``: a finished run of ``base(overrides) + overrides``, trained once, with its
    ``run_info.json`` (the composed config) beside ``model.pt``."""
    cache: dict[tuple[str, ...], Path] = {}

    def make(*overrides: str) -> Path:
        if overrides not in cache:
            d = tmp_path_factory.mktemp("run")
            cfg = compose_config(*base(overrides), f"data.root={d / 'data'}", *overrides)
            run(to_objects(cfg), d, seed=seed)
            (d / "run_info.json").write_text(json.dumps({"config": OmegaConf.to_container(cfg, resolve=True)}))
            cache[overrides] = d
        return cache[overrides]

    return make


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """``trained(*overrides)``: a tiny grid run (a VMAS one with ``task=vmas`` among the overrides)."""
    return _runs(tmp_path_factory, lambda o: VMAS if "task=vmas" in o else GRID, seed=0)


@pytest.fixture(scope="module")
def trained_cora(tmp_path_factory):
    """``trained_cora(*overrides)``: a short Cora run."""
    from dcomm.data import DEFAULT_SEED_DIR

    if not (DEFAULT_SEED_DIR / "Cora" / "raw").is_dir():
        pytest.skip(f"Cora raw files not found at {DEFAULT_SEED_DIR}")
    return _runs(tmp_path_factory, lambda o: CORA + ([] if any(x.startswith("model=") for x in o) else GAT_HEADS), seed=1)
