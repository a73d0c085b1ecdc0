"""Tiny trained grid runs for the execution tests (``tests/`` is on ``sys.path``)."""

from __future__ import annotations

import json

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


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """``trained(*overrides)``: the directory of a finished tiny grid run (a VMAS one with
    ``task=vmas`` among the overrides), trained once per module."""
    cache: dict[tuple[str, ...], object] = {}

    def make(*overrides: str):
        if overrides not in cache:
            d = tmp_path_factory.mktemp("run")
            base = VMAS if "task=vmas" in overrides else GRID
            cfg = compose_config(*base, f"data.root={d / 'data'}", *overrides)
            run(to_objects(cfg), d, seed=0)
            (d / "run_info.json").write_text(json.dumps({"config": OmegaConf.to_container(cfg, resolve=True)}))
            cache[overrides] = d
        return cache[overrides]

    return make


CORA = ["task=cora", "train.epochs=8", "train.threads=1", "logger=csv"]


@pytest.fixture(scope="module")
def trained_cora(tmp_path_factory):
    """``trained_cora(*overrides)``: the directory of a finished short Cora run (once per module)."""
    from dcomm.data import DEFAULT_SEED_DIR

    if not (DEFAULT_SEED_DIR / "Cora" / "raw").is_dir():
        pytest.skip(f"Cora raw files not found at {DEFAULT_SEED_DIR}")
    cache: dict[tuple[str, ...], object] = {}

    def make(*overrides: str):
        if overrides not in cache:
            d = tmp_path_factory.mktemp("cora")
            cfg = compose_config(*CORA, f"data.root={d / 'data'}", *overrides)
            run(to_objects(cfg), d, seed=1)
            (d / "run_info.json").write_text(json.dumps({"config": OmegaConf.to_container(cfg, resolve=True)}))
            cache[overrides] = d
        return cache[overrides]

    return make
