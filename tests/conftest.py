from __future__ import annotations

import os

import pytest

os.environ.setdefault("WANDB_MODE", "disabled")


@pytest.fixture(scope="session")
def cora(tmp_path_factory):
    from dcomm.data import DEFAULT_SEED_DIR, load_planetoid

    if not (DEFAULT_SEED_DIR / "Cora" / "raw").is_dir():
        pytest.skip(f"Cora raw files not found at {DEFAULT_SEED_DIR}")
    return load_planetoid("Cora", tmp_path_factory.mktemp("data"))[0]
