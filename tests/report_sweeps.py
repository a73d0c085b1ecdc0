"""Synthetic sweeps written once per test session (read-only: a test that changes one copies it), and their
reports: the ``sweeps`` and ``reports`` fixtures of ``tests/report/`` and ``tests/tasks/`` (their conftest.py
imports them)."""

from __future__ import annotations

import copy
from pathlib import Path

import pytest

from report_synth import CORA_BASE, GRID_BASE, compose, write_optuna, write_run, write_sweep

LEVELS_ARMS = "real8,m16,m2,m2_wide"
PENALTY_ARMS = "m16_lam0,m16_lam1e-3,m16_lam1e-1,m16_lam0.3,m8_lam0,m8_lam1e-1,real8,real1,m16_h4,m16_h4_lam1e-1"
SWARM_BASE = {**copy.deepcopy(CORA_BASE),
              "task": {"name": "swarm", "flock": 7}, "channel": {"name": "pigeon", "range": 5},
              "model": {"name": "mlp", "width": 32}, "train": {"name": "sgd", "steps": 50, "threads": 1}}


def swarm_values(cfg):
    w = cfg["model"]["width"]
    return {"score": 0.1 * cfg["seed"] + w / 100, "distance_left": 3.0 - cfg["seed"], "solved": True,
            "wall_seconds": 12.0, "steps_per_s": 99.0, "note": "text"}


def swarm_curve(cfg):
    return [{"step": s, "reward": s * cfg["model"]["width"] / 32 + cfg["seed"], "spread": 1.0 / s, "seconds": s}
            for s in range(1, 6)]


@pytest.fixture(scope="session")
def sweeps(tmp_path_factory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("sweeps")
    out = {"root": root, "cora": root / "cora", "levels": root / "cora" / "cora_levels",
           "penalty": root / "cora" / "cora_penalty", "grid": root / "grid", "grid_single": root / "grid_single",
           "optuna": root / "optuna", "swarm": root / "swarm"}
    write_sweep(out["levels"], {"arm": LEVELS_ARMS, "seed": "0,1,2"}, [f"data.root={root / 'data'}"],
                started="2025-03-01T10:00:00+00:00")
    # the penalty preset sets a penalty schedule, which does nothing at lambda = 0: its real8 and m16_lam0
    # jobs are the same computations as cora_levels' real8 and m16, seeds 0-2, run again at another commit
    write_sweep(out["penalty"], {"arm": PENALTY_ARMS, "seed": "0,1,2"}, ["loss.delay=20", "loss.ramp=20"],
                started="2025-03-02T08:30:00+00:00", commit="fedcba9876543210fedcba9876543210fedcba98", dirty=True)
    write_sweep(out["grid"], {"grid_arm": "g_m16,g_m2_n2", "seed": "0,1"}, base=GRID_BASE)
    write_run(out["grid_single"], compose(["grid_arm=g_rcl40", "task.target_ratio=100"], GRID_BASE),
              ["grid_arm=g_rcl40", "task.target_ratio=100"])
    write_optuna(out["optuna"], [0.0, 0.001, 0.3])
    for i, (width, seed) in enumerate([(32, 0), (32, 1), (32, 2), (64, 0), (64, 1)]):
        over = [f"model.width={width}", f"seed={seed}"]
        write_run(out["swarm"] / f"run{i}", compose(over, SWARM_BASE), over, values=swarm_values,
                  curve=swarm_curve, label="pigeon post r=5")
    return out


class Reports:
    """Reports of the synthetic sweeps, each built the first time a test asks for it."""

    def __init__(self, sweeps: dict[str, Path], out: Path) -> None:
        self.sweeps, self.out, self.built = sweeps, out, {}

    def __getitem__(self, name: str) -> Path:
        """The report's folder (``report.md`` and every CSV and PNG in it)."""
        if name not in self.built:
            from dcomm.report.collect import collect
            from dcomm.report.document import build_report

            build_report(collect(self.sweeps[name]), self.out / name)
            self.built[name] = self.out / name
        return self.built[name]


@pytest.fixture(scope="session")
def reports(sweeps, tmp_path_factory) -> Reports:
    return Reports(sweeps, tmp_path_factory.mktemp("reports"))
