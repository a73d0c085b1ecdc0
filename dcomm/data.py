"""Planetoid data: copy raw files from a seed folder, verify checksums, load through PyG."""

from __future__ import annotations

import hashlib
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Optional

RAW_SUFFIXES = ("x", "tx", "allx", "y", "ty", "ally", "graph", "test.index")
NAMES = ("Cora", "CiteSeer", "PubMed")
REPO_ROOT = Path(__file__).resolve().parents[1]
DEFAULT_SEED_DIR = REPO_ROOT.parent / "shared" / "data" / "planetoid"


class DataError(ValueError):
    """A data folder that is missing, incomplete or corrupt."""


@dataclass
class DataConfig:
    """Schema of the ``data`` node in ``conf/config.yaml``."""

    root: str
    seed_dir: Optional[str]
    verify: bool


def raw_names(name: str) -> list[str]:
    return [f"ind.{name.lower()}.{s}" for s in RAW_SUFFIXES]


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def read_checksums(path: Path) -> dict[str, str]:
    """Parse a ``sha256sum``-style file into ``{file name: digest}``."""
    out = {}
    for line in path.read_text().splitlines():
        if line.strip():
            digest, fname = line.split(maxsplit=1)
            out[fname.strip().lstrip("*")] = digest
    return out


def resolve_seed_dir(seed_dir: Optional[str]) -> Optional[Path]:
    """The configured seed folder, or the shared folder beside the repository when it exists."""
    if seed_dir:
        return Path(seed_dir).expanduser()
    return DEFAULT_SEED_DIR if DEFAULT_SEED_DIR.is_dir() else None


def verify_raw(raw_dir: Path, name: str, checksums: dict[str, str]) -> None:
    """Raise :class:`DataError` naming the first raw file that is missing or has a wrong digest."""
    for fname in raw_names(name):
        path = raw_dir / fname
        if not path.is_file():
            raise DataError(f"data file missing: {path}")
        want = checksums.get(fname)
        if want is not None and sha256(path) != want:
            raise DataError(f"data file corrupt (sha256 mismatch): {path}")


def prepare_raw(name: str, root: str | Path, seed_dir: Optional[str] = None, verify: bool = True) -> Path:
    """Make ``root/name/raw`` hold verified raw files; return ``root``.

    Files already under ``root`` are used as they are; missing ones are copied from the seed
    folder (``seed_dir``, else ``../shared/data/planetoid`` beside the repository). Checksums come
    from ``<seed>/<name>.sha256`` or ``<root>/<name>.sha256``. With neither raw files nor a seed
    folder, PyG downloads them (needs internet).
    """
    if name not in NAMES:
        raise DataError(f"dataset must be one of {', '.join(NAMES)}; got {name!r}")
    root = Path(root).expanduser()
    raw = root / name / "raw"
    seed = resolve_seed_dir(seed_dir)
    if seed_dir and not (seed / name / "raw").is_dir():
        raise DataError(f"data.seed_dir has no {name}/raw folder: {seed}")
    sums_file = next((p for p in (root / f"{name}.sha256", seed and seed / f"{name}.sha256") if p and p.is_file()), None)
    checksums = read_checksums(sums_file) if sums_file else {}
    missing = [f for f in raw_names(name) if not (raw / f).is_file()]
    if missing and seed is not None and (seed / name / "raw").is_dir():
        src = seed / name / "raw"
        if verify:
            verify_raw(src, name, checksums)
        raw.mkdir(parents=True, exist_ok=True)
        for fname in missing:
            tmp = raw / f".{fname}.tmp"
            shutil.copyfile(src / fname, tmp)
            tmp.replace(raw / fname)
        if sums_file is not None and not (root / f"{name}.sha256").exists():
            shutil.copyfile(sums_file, root / f"{name}.sha256")
    elif missing and raw.is_dir() and len(missing) < len(RAW_SUFFIXES):
        raise DataError(f"data file missing: {raw / missing[0]}")
    if verify and all((raw / f).is_file() for f in raw_names(name)):
        verify_raw(raw, name, checksums)
    return root


def load_planetoid(name: str, root: str | Path, seed_dir: Optional[str] = None, verify: bool = True):
    """Load a Planetoid dataset (standard public split) with row-normalized features."""
    import torch_geometric.transforms as T
    from torch_geometric.datasets import Planetoid

    root = prepare_raw(name, root, seed_dir, verify)
    try:
        return Planetoid(str(root), name, split="public", transform=T.NormalizeFeatures())
    except Exception as exc:  # PyG's reader fails deep inside numpy/pickle on bad files
        raise DataError(f"could not read {name} from {root / name}: {exc}") from exc
