"""dcomm.tasks.cora.bits_figures: the Pareto fronts of Optuna sweeps (Fig. 6); Fig. 7's panels: test_accounting.py."""

from __future__ import annotations

import json
import shutil

import yaml

from dcomm.tasks.cora.bits_figures import pareto_fronts
from dcomm.report.collect import collect


def test_optuna_pareto_front_from_results_and_from_runs(sweeps, tmp_path):
    col = collect(sweeps["optuna"])
    (sweep,) = col.sweeps
    assert sweep.sweeper == "optuna" and sweep.n_expected == 3 and sweep.never_started() == []
    assert sweep.objectives == ["val_acc", "expected_bits_per_edge"]
    results = yaml.safe_load((sweeps["optuna"] / "optimization_results.yaml").read_text())
    (front,), notes = pareto_fronts(col.sweeps)
    assert notes == [] and front[:2] == ("expected_bits_per_edge", "val_acc")
    want = sorted((s["values"][1], s["values"][0]) for s in results["solutions"])
    assert sorted(map(tuple, front[2].tolist())) == want and front[3] == "optimization_results.yaml"

    # without the results file (an interrupted study) the front comes from the finished trials
    copy = tmp_path / "study"
    shutil.copytree(sweeps["optuna"], copy)
    (copy / "optimization_results.yaml").unlink()
    shutil.rmtree(copy / "2")
    col = collect(copy)
    assert col.sweeps[0].never_started() == ["trial #2"]
    (front,), _ = pareto_fronts(col.sweeps)
    pts = [(m["expected_bits_per_edge"], m["val_acc"])
           for m in (json.loads(p.read_text()) for p in sorted(copy.rglob("metrics.json")))]
    best = [p for p in pts if not any(q[0] <= p[0] and q[1] >= p[1] and q != p for q in pts)]
    assert sorted(map(tuple, front[2].tolist())) == sorted(best)
    assert front[3] == "computed from 2 finished trials (no optimization_results.yaml)"
