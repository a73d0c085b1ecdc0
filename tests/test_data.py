"""Planetoid data preparation: seed copies, checksum verification, errors that name the file."""

from __future__ import annotations

import shutil
import socket
from pathlib import Path

import pytest

import dcomm.data as data
from dcomm.data import DataError, load_planetoid, prepare_raw, raw_names, read_checksums, sha256


@pytest.fixture
def no_default_seed(monkeypatch, tmp_path):
    """Hide the shared seed folder so prepare_raw cannot fill gaps from it."""
    monkeypatch.setattr(data, "DEFAULT_SEED_DIR", tmp_path / "no_such_seed")


def _flip_byte(path: Path, offset: int = 100) -> None:
    buf = bytearray(path.read_bytes())
    buf[offset] ^= 0xFF
    path.chmod(0o644)
    path.write_bytes(bytes(buf))


def test_prepare_raw_copies_seed_files_with_matching_checksums(seed_dir, tmp_path):
    root = tmp_path / "root"
    assert prepare_raw("Cora", root, str(seed_dir)) == root
    want = read_checksums(seed_dir / "Cora.sha256")
    assert sorted(want) == sorted(raw_names("Cora"))
    for fname in raw_names("Cora"):
        copy = root / "Cora" / "raw" / fname
        assert copy.is_file(), fname
        assert sha256(copy) == want[fname], fname
    # the checksum file travels with the copies, and no temporary files are left behind
    assert read_checksums(root / "Cora.sha256") == want
    assert not [p.name for p in (root / "Cora" / "raw").iterdir() if p.name.startswith(".")]


def test_corrupt_copy_under_root_raises_naming_the_file(seed_dir, tmp_path):
    root = tmp_path / "root"
    prepare_raw("Cora", root, str(seed_dir))
    bad = root / "Cora" / "raw" / "ind.cora.tx"
    _flip_byte(bad)
    with pytest.raises(DataError, match="sha256 mismatch") as info:
        prepare_raw("Cora", root, str(seed_dir))
    assert str(bad) in str(info.value)


def test_root_with_missing_files_raises_naming_the_missing_file(seed_dir, tmp_path, no_default_seed):
    root = tmp_path / "root"
    raw = root / "Cora" / "raw"
    raw.mkdir(parents=True)
    names = raw_names("Cora")
    missing = "ind.cora.graph"
    for fname in names:
        if fname != missing:
            shutil.copyfile(seed_dir / "Cora" / "raw" / fname, raw / fname)
    with pytest.raises(DataError, match="missing") as info:
        prepare_raw("Cora", root)  # no seed_dir, and the default seed is hidden
    assert str(raw / missing) in str(info.value)


def test_unknown_dataset_raises(tmp_path):
    with pytest.raises(DataError, match="Cora, CiteSeer, PubMed") as info:
        prepare_raw("Nope", tmp_path / "root")
    assert "'Nope'" in str(info.value)
    assert not (tmp_path / "root").exists()


def test_load_planetoid_cora_from_seed_without_network(seed_dir, tmp_path, monkeypatch):
    from torch_geometric.datasets import Planetoid

    def no_network(*args, **kwargs):
        raise AssertionError("load_planetoid tried to use the network")

    monkeypatch.setattr(Planetoid, "download", no_network)
    monkeypatch.setattr(socket.socket, "connect", no_network)
    monkeypatch.setattr(socket, "create_connection", no_network)

    ds = load_planetoid("Cora", tmp_path / "root", str(seed_dir))
    g = ds[0]
    assert g.num_nodes == 2708
    assert ds.num_features == 1433 and g.x.shape == (2708, 1433)
    assert ds.num_classes == 7 and int(g.y.max()) == 6
    assert int(g.train_mask.sum()) == 140
    assert int(g.val_mask.sum()) == 500
    assert int(g.test_mask.sum()) == 1000
    assert not bool((g.train_mask & g.val_mask).any() | (g.val_mask & g.test_mask).any()
                    | (g.train_mask & g.test_mask).any())
    assert (tmp_path / "root" / "Cora" / "processed").is_dir()
