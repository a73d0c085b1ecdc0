"""The dcomm sweeper plugin (hydra_plugins/dcomm_sweeper) and ``dcomm --help``.

In-process: packaging, the job batches the sweeper hands a launcher, a real tiny multirun of a preset (and,
slow, its relaunch), a bad arm line and ``--help`` (:func:`dcomm.cli.main`, the entry point of the command:
Hydra finds the sweeper by the same plugin scan). As a subprocess: discovery in the installed environment
(``--help`` as a real command with plugins: test_plugins.py; the real command's sweeps: test_launchers.py,
test_tracking.py, test_runner.py; the parallel launchers through this sweeper, slow, below).
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import tempfile
import tomllib
from pathlib import Path
from types import SimpleNamespace

import pytest
from omegaconf import OmegaConf

from dcomm.sweeps import SWEEPERS, job_list

REPO = Path(__file__).resolve().parents[1]
TARGET = "hydra_plugins.dcomm_sweeper.dcomm_sweeper.DcommSweeper"


def _env(**extra: str) -> dict[str, str]:
    return {**os.environ, "WANDB_MODE": "disabled", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", **extra}


def _dcomm(cwd: Path, *args: str, timeout: int = 180) -> subprocess.CompletedProcess:
    """``python -m dcomm.cli`` of this checkout (PYTHONPATH), in ``cwd``."""
    cwd.mkdir(parents=True, exist_ok=True)
    env = _env(PYTHONPATH=os.pathsep.join(filter(None, [str(REPO), os.environ.get("PYTHONPATH")])))
    return subprocess.run([sys.executable, "-m", "dcomm.cli", *args], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=timeout)


# -- discovery and packaging -----------------------------------------------------------------------------
def test_the_installed_environment_discovers_the_sweeper(tmp_path):
    """What `make install` gives: no PYTHONPATH, outside the repository, Hydra's plugin scan finds it."""
    code = ("from hydra.core.plugins import Plugins; from hydra.plugins.sweeper import Sweeper; "
            "from hydra.core.config_store import ConfigStore; "
            "print([f'{c.__module__}.{c.__name__}' for c in Plugins.instance().discover(Sweeper)]); "
            "print(ConfigStore.instance().list('hydra/sweeper'))")
    env = {k: v for k, v in _env().items() if k != "PYTHONPATH"}
    proc = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr
    sweepers, configs = proc.stdout.splitlines()
    assert TARGET in sweepers
    assert "hydra_plugins.hydra_optuna_sweeper.optuna_sweeper.OptunaSweeper" in sweepers  # still beside it
    assert "'dcomm.yaml'" in configs
    assert SWEEPERS[TARGET] == "dcomm"


def test_pyproject_packages_the_plugin():
    from setuptools import find_namespace_packages

    find = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"]["find"]
    assert find.get("namespaces", True)
    found = set(find_namespace_packages(where=str(REPO), include=find["include"]))
    assert {"dcomm", "hydra_plugins", "hydra_plugins.dcomm_sweeper"} <= found
    assert not {p for p in found if p.split(".")[0] not in ("dcomm", "hydra_plugins")}  # no tests, conf, outputs
    assert not (REPO / "hydra_plugins" / "__init__.py").exists()  # a namespace shared with the installed plugins


# -- the job batches it hands the launcher ---------------------------------------------------------------
class _Launcher:
    def __init__(self) -> None:
        self.calls: list[tuple[int, list[list[str]]]] = []

    def launch(self, batch, initial_job_idx):
        self.calls.append((initial_job_idx, [list(j) for j in batch]))
        return [SimpleNamespace(return_value=None) for _ in batch]


def _sweep(sweeper, tmp_path, arguments):
    launcher = _Launcher()
    sweeper.hydra_context = SimpleNamespace(config_loader=None)
    sweeper.config = OmegaConf.create({"hydra": {"sweep": {"dir": str(tmp_path / "sweep")}}})
    sweeper.launcher = launcher
    sweeper.validate_batch_is_legal = lambda batch: None  # composing needs the app's config; not under test
    sweeper.sweep(arguments)
    assert (tmp_path / "sweep" / "multirun.yaml").is_file()
    return launcher.calls


def test_sweeper_launches_job_list_in_order_with_job_numbers(tmp_path):
    from hydra_plugins.dcomm_sweeper.dcomm_sweeper import DcommSweeper

    params = {"seed": "range(2)"}
    arms = ["channel=discrete channel.levels=16,8 loss.lam=0,1", "channel=real"]
    args = ["train.epochs=5"]
    sweeper = DcommSweeper(max_batch_size=4, params=params, arms=arms)
    calls = _sweep(sweeper, tmp_path, args)
    jobs = job_list(params, arms, args)
    assert len(jobs) == (4 + 1) * 2
    assert [start for start, _ in calls] == [0, 4, 8]  # job numbers continue across batches
    assert [job for _, batch in calls for job in batch] == jobs
    assert calls[0][1][0] == ["channel=discrete", "channel.levels=16", "loss.lam=0", "seed=0", "train.epochs=5"]
    assert calls[-1][1][-1] == ["channel=real", "seed=1", "train.epochs=5"]


@pytest.mark.parametrize("arms", [None, []])
def test_without_arms_it_is_the_basic_sweeper(tmp_path, arms):
    from hydra._internal.core_plugins.basic_sweeper import BasicSweeper
    from hydra_plugins.dcomm_sweeper.dcomm_sweeper import DcommSweeper

    params, args = {"seed": "range(3)", "channel.levels": "16,8"}, ["channel.levels=4,2", "train.epochs=5"]
    ours = _sweep(DcommSweeper(max_batch_size=None, params=params, arms=arms), tmp_path / "ours", args)
    basic = _sweep(BasicSweeper(max_batch_size=None, params=params), tmp_path / "basic", args)
    assert ours == basic
    assert len(ours[0][1]) == 6


# -- a real multirun through the plugin ------------------------------------------------------------------
LEVELS_JOBS = [
    "0_channel=real,{common}",
    "1_channel.levels=16,channel=discrete,{common}",
    "2_channel.levels=8,channel=discrete,{common}",
    "3_channel.levels=4,channel=discrete,{common}",
    "4_channel.levels=2,channel=discrete,{common}",
    "5_arm=m2_wide,{common}",
]


def _tiny_levels_multirun(tmp_path, seed_dir, dcomm_main) -> tuple[Path, list[str], list[str]]:
    """cora_levels at one seed and one epoch, every arm at two heads (the command line fixes a preset's key,
    m2_wide's too), in-process (dcomm.cli.main), and what its folder holds; returns the sweep folder, the
    command line and the job names."""
    sweep = tmp_path / "sweep"
    args = ["experiment=cora_levels", "train.epochs=1", "model.heads=2", 'hydra.sweeper.params.seed="range(1)"',
            f"hydra.sweep.dir={sweep}", f"data.root={tmp_path / 'data'}", f"data.seed_dir={seed_dir}", "logger=csv",
            "train.threads=1", "train.patience=0", "train.log_every=0", "progress=false"]
    proc = dcomm_main(*args, run_dir=False)
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0, out
    assert "Traceback" not in out
    common = ("experiment=cora_levels,model.heads=2,seed=0,train.epochs=1,train.log_every=0,train.patience=0,"
              "train.threads=1")
    expected = [name.format(common=common) for name in LEVELS_JOBS]
    assert sorted(p.name for p in sweep.iterdir() if p.is_dir()) == sorted(expected)
    ran = []
    for name in expected:
        metrics = json.loads((sweep / name / "metrics.json").read_text())
        config = OmegaConf.load(sweep / name / ".hydra" / "config.yaml")
        ran.append((metrics["channel"], metrics["levels"], config.model.heads, config.model.out_heads, config.seed))
    assert ran == [("real", None, 2, 1, 0), *[("discrete", m, 2, 1, 0) for m in (16, 8, 4, 2)],
                   ("discrete", 2, 2, 8, 0)]
    multirun = OmegaConf.load(sweep / "multirun.yaml")
    assert multirun.hydra.sweeper._target_ == TARGET
    assert list(multirun.hydra.sweeper.arms) == ["channel=real", "channel=discrete channel.levels=16,8,4,2",
                                                 "arm=m2_wide"]
    # what another reader of the sweep (dcomm-report) gets from multirun.yaml alone: the same job names
    jobs = job_list(multirun.hydra.sweeper.params, multirun.hydra.sweeper.arms, list(multirun.hydra.overrides.task))
    assert len(jobs) == len(expected)
    return sweep, args, expected


def test_tiny_cora_levels_multirun(tmp_path, seed_dir, dcomm_main):
    _tiny_levels_multirun(tmp_path, seed_dir, dcomm_main)


@pytest.mark.slow  # a second sweep's worth of composing; make test relaunches a sweep, skipping its finished job, in
# test_runner.py::test_sweep_relaunch_skips_finished_jobs_and_resumes_the_interrupted_one, and checks that this
# sweeper makes the same job list each time in test_sweeps.py::test_job_order_is_deterministic_and_seed_varies_fastest
# and test_sweeper_launches_job_list_in_order_with_job_numbers
def test_tiny_cora_levels_multirun_and_its_relaunch(tmp_path, seed_dir, dcomm_main):
    sweep, args, expected = _tiny_levels_multirun(tmp_path, seed_dir, dcomm_main)
    # relaunching (in-process, dcomm.cli.main): the same job numbers and names, every job skipped (finished
    # with the same config)
    stamps = {name: (sweep / name / "metrics.json").stat().st_mtime_ns for name in expected}
    again = dcomm_main(*args, run_dir=False)
    assert again.returncode == 0, again.stdout + again.stderr
    assert sorted(p.name for p in sweep.iterdir() if p.is_dir()) == sorted(expected)
    assert {name: (sweep / name / "metrics.json").stat().st_mtime_ns for name in expected} == stamps
    assert (again.stdout + again.stderr).count("skipping") == len(expected)


@pytest.mark.parametrize(
    "arms, needle",
    [
        ('hydra.sweeper.arms=["channel=real","channel=discrete channel.levels=16,1"]',
         "dcomm: error: channel.levels must be an integer >= 2, got 1"),
        ('hydra.sweeper.arms=["channel=real","channel.levels=(16"]', "dcomm: error: bad override in hydra.sweeper.arms[1]: "),
    ],
    ids=["value", "syntax"],
)
def test_a_bad_value_inside_an_arm_line_is_one_line(tmp_path, arms, needle, dcomm_main, assert_one_line_error,
                                                   assert_nothing_written):
    proc = dcomm_main("experiment=cora_levels", arms, f"hydra.sweep.dir={tmp_path / 'sweep'}", run_dir=False)
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert assert_one_line_error(proc).startswith(needle), proc.stderr
    assert_nothing_written(tmp_path)  # no sweep dir, no data, nothing in the working directory


@pytest.mark.slow
@pytest.mark.parametrize("launcher", ["joblib", "ray"])
def test_parallel_launchers_run_the_arms(tmp_path, seed_dir, launcher):
    sweep = tmp_path / "sweep"
    ray_tmp = tempfile.TemporaryDirectory(prefix="dray", dir="/tmp")  # Ray's socket paths must stay short
    extra = ["hydra.launcher.ray.init.num_cpus=2", f"hydra.launcher.ray.init._temp_dir={ray_tmp.name}"] \
        if launcher == "ray" else []
    with ray_tmp:
        proc = _dcomm(tmp_path / "cwd", "experiment=cora_penalty", f"launcher={launcher}", *extra, "train.epochs=3",
                      'hydra.sweeper.arms=["channel=discrete channel.levels=8 loss.lam=0,0.3","channel=real"]',
                      "loss.delay=1", "loss.ramp=1", 'hydra.sweeper.params.seed="range(1)"', f"hydra.sweep.dir={sweep}",
                      f"data.root={tmp_path / 'data'}", f"data.seed_dir={seed_dir}", "logger=csv", "train.threads=1",
                      "train.patience=0", "train.log_every=0", "progress=false", timeout=400)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    names = sorted(p.name for p in sweep.iterdir() if p.is_dir())
    assert [n.split("_", 1)[0] for n in names] == ["0", "1", "2"]
    assert [json.loads((sweep / n / "metrics.json").read_text())["lam"] for n in names] == [0.0, 0.3, 0.0]
    assert "channel=real" in names[2]


# -- dcomm --help ----------------------------------------------------------------------------------------
def test_help_names_dcomm_lists_groups_options_and_presets(dcomm_main):
    proc = dcomm_main("--help", "task=gridnav", run_dir=False)
    text = proc.stdout
    assert proc.returncode == 0, proc.stderr
    assert text.startswith("dcomm: ")
    assert "_schema" not in text
    assert "powered by Hydra" not in text
    assert "make run" in text and "make test" in text
    table = text[text.index("== Config groups"):text.index("== Presets")]
    rows = {m.group(1): m for m in re.finditer(r"^  (\w+) {2,}(.+?) {2,}(.+?) {2,}(\S+)$", table, re.M)}
    groups = sorted(p.name for p in (REPO / "conf").iterdir() if p.is_dir() and p.name != "hydra")
    assert sorted(set(rows) - {"group"}) == groups
    for group in groups:
        options = sorted(p.stem for p in (REPO / "conf" / group).glob("*.yaml"))
        shown = rows[group].group(2)
        if group == "experiment":
            assert shown == "the presets below"
        else:
            assert shown.split(", ") == options, group
    # "selected": what this command line composes (task=gridnav picks env, model and train)
    selected = {g: rows[g].group(4) for g in groups}
    assert selected == {"arm": "None", "channel": "discrete", "env": "gridnav", "experiment": "None", "faults": "none",
                        "launcher": "local", "logger": "wandb", "loss": "length", "model": "ffcomm", "task": "gridnav",
                        "teacher": "None", "train": "a2c"}
    presets = text[text.index("== Presets"):]
    for preset in sorted(p.stem for p in (REPO / "conf" / "experiment").glob("*.yaml")):
        assert re.search(rf"^  {preset} ", presets, re.M), preset


def test_help_is_printed_from_one_composition_unless_hydra_must(tmp_path):
    """dcomm prints its own template (Hydra would list every config group twice first, seconds of CPU); a
    template with Hydra's placeholders, or a flag that changes the config search, is left to Hydra."""
    from dcomm.cli import UserError, app_help

    text = app_help(["--help", "task=gridnav", "hydra.help.template=${hydra.job.name} $$5 ${hydra.runtime.choices.env}"])
    assert text == "cli $5 gridnav"  # Hydra's job name and $$ escape, this command line's choices
    assert app_help(["--help", "hydra.help.template=$FLAGS_HELP"]) is None
    assert app_help(["--help", "--config-dir", str(tmp_path)]) is None
    assert app_help(["--help", "channel=nope", "--nonsense"]) is None  # argparse's error: Hydra's parser says it
    with pytest.raises(UserError, match="channel=nope: no such option"):
        app_help(["--help", "channel=nope"])
