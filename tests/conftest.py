from __future__ import annotations

import os
from pathlib import Path

import pytest
from hypothesis import settings

os.environ.setdefault("WANDB_MODE", "disabled")

# CI runs the same hypothesis examples every time (a failure there is reproducible, never luck);
# a local run explores new ones.
settings.register_profile("ci", derandomize=True, print_blob=True)
if os.environ.get("CI"):
    settings.load_profile("ci")


@pytest.fixture(scope="session")
def cora(tmp_path_factory):
    from dcomm.data import DEFAULT_SEED_DIR, load_planetoid

    if not (DEFAULT_SEED_DIR / "Cora" / "raw").is_dir():
        pytest.skip(f"Cora raw files not found at {DEFAULT_SEED_DIR}")
    return load_planetoid("Cora", tmp_path_factory.mktemp("data"))[0]


@pytest.fixture(scope="session")
def seed_dir() -> Path:
    """The shared raw Planetoid folder beside the repository (read-only)."""
    from dcomm.data import DEFAULT_SEED_DIR as seed

    if not (seed / "Cora" / "raw").is_dir() or not (seed / "Cora.sha256").is_file():
        pytest.skip(f"raw Cora seed files not found at {seed} (expected Cora/raw/ and Cora.sha256)")
    return seed
