"""dcomm.report.collect: runs, sweeps and each run's effective config, read from what dcomm leaves on disk."""

from __future__ import annotations

import json
import math
import shutil

import yaml

from dcomm.report.collect import (collect, effective_config, expand_basic, load_run,
                                  read_curve)

from report_synth import COMMIT, compose, write_run, write_sweep


def test_sweeps_and_their_job_lists(sweeps):
    col = collect(sweeps["cora"])
    assert [s.path.name for s in col.sweeps] == ["cora_levels", "cora_penalty"]
    levels, penalty = col.sweeps
    assert (levels.sweeper, levels.n_expected, len(levels.runs)) == ("basic", 12, 12)
    assert (penalty.n_expected, len(penalty.runs), penalty.never_started()) == (30, 30, [])
    top = yaml.safe_load((sweeps["levels"] / "multirun.yaml").read_text())["hydra"]
    jobs = expand_basic(top["sweeper"]["params"], top["overrides"]["task"])
    data = f"data.root={sweeps['root'] / 'data'}"
    assert jobs[:2] == [["arm=real8", "seed=0", data], ["arm=real8", "seed=1", data]]
    for run in levels.runs:
        assert jobs[run.job_num] == run.overrides


def test_the_dcomm_sweepers_arm_lines(tmp_path):
    arms = ["channel=real", "channel=discrete channel.levels=16,2"]
    runs = write_sweep(tmp_path / "sweep", {"seed": "0,1"}, ["train.epochs=12"], arms=arms, skip=[3])
    (sweep,) = collect(tmp_path / "sweep").sweeps
    assert sweep.sweeper == "dcomm" and sweep.n_expected == 6 and len(sweep.runs) == len(runs) == 5
    assert sweep.expected[0] == ["channel=real", "seed=0", "train.epochs=12"]
    assert sweep.never_started() == ["#3: channel=discrete channel.levels=16 seed=1 train.epochs=12"]


def test_a_moved_sweep_is_still_one_sweep(sweeps, tmp_path):
    moved = tmp_path / "elsewhere" / "deeper"
    shutil.copytree(sweeps["levels"], moved)  # hydra.yaml still names the old absolute paths
    col = collect(tmp_path / "elsewhere")
    assert [s.path for s in col.sweeps] == [moved] and len(col.sweeps[0].runs) == 12


def test_effective_config_from_metrics_then_hydra_config(sweeps, tmp_path):
    finished = load_run(next(sweeps["penalty"].glob("2_*")))
    assert finished.config_source == "metrics" and finished.config_known
    assert finished.effective == json.loads((finished.path / "metrics.json").read_text())["config"]
    assert finished.channel_label == "M=16" and finished.task == "cora" and finished.seed == 2
    assert finished.info["git"]["commit"] != COMMIT  # the penalty sweep ran at another commit

    unfinished = tmp_path / "run"
    shutil.copytree(finished.path, unfinished)
    (unfinished / "metrics.json").unlink()
    run = load_run(unfinished)
    assert run.status == "unfinished" and run.config_source == "hydra"
    assert run.effective == finished.effective  # .hydra/config.yaml reduced the same way
    assert run.channel_label == "discrete"  # no metrics.json: the channel's config name


def test_the_reduction_drops_what_does_not_change_results():
    cfg = compose(["arm=m16_lam0", "loss.delay=20", "loss.ramp=20", "train.threads=4"])
    eff = effective_config(cfg)
    assert set(eff) == {"task", "channel", "loss", "model", "train"}  # no data, logger, seed; env: None here
    assert not {"threads", "checkpoint_every", "log_every"} & set(eff["train"])
    assert "delay" not in eff["loss"] and "ramp" not in eff["loss"]  # lam == 0: no schedule
    assert eff["channel"]["levels"] == 16 and eff["model"]["hidden"] == 8
    penalized = effective_config(compose(["arm=m16_lam1e-1"]))
    assert penalized["loss"] == {"name": "length", "lam": 0.1, "delay": 100, "ramp": 100}


def test_older_runs_without_the_effective_config(tmp_path):
    run_dir = write_run(tmp_path / "old", compose(["arm=m8", "seed=3"]), ["arm=m8", "seed=3"], label=False)
    shutil.rmtree(run_dir / ".hydra")
    m = json.loads((run_dir / "metrics.json").read_text())
    m["config"] = {"model": m["config"]["model"], "train": {"name": "cora", "epochs": 12, "threads": 1}}
    (run_dir / "metrics.json").write_text(json.dumps(m))
    run = load_run(run_dir)
    assert run.config_source == "metrics (old format)" and not run.config_known
    assert run.effective["channel"] == {"name": "discrete", "levels": 8} and "threads" not in run.effective["train"]
    del m["config"]
    (run_dir / "metrics.json").write_text(json.dumps(m))
    run = load_run(run_dir)
    assert run.config_source == "descriptor"
    assert run.effective == {"task": {"name": "cora"}, "channel": {"name": "discrete", "levels": 8},
                             "loss": {"lam": 0.0}}


def test_train_csv_torn_last_row_and_empty_cells(tmp_path):
    path = tmp_path / "train.csv"
    path.write_text("epoch,loss,val_acc\r\n1,0.5,\r\n2,0.4,0.6\r\n3,0.3")
    curve = read_curve(path)
    assert curve["epoch"].tolist() == [1.0, 2.0] and math.isnan(curve["val_acc"][0])
    assert read_curve(tmp_path / "missing.csv") == {}
