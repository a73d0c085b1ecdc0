"""Launchers end to end: the same real 4-job Cora sweep under local, joblib, Ray and an Optuna study.

The local reference sweep runs in-process (:func:`dcomm.cli.main`, the local launcher runs its jobs in the
calling process anyway), so does the joblib one (its jobs run in joblib's worker processes); Ray and Optuna
sweeps are ``dcomm -m`` subprocesses (a few seconds of imports each). The jobs train 2 epochs of a 2-head GAT, CSV logs only. Same seed, same metrics on CPU:
joblib's and Ray's jobs must equal the local launcher's exactly.
The Ray and Optuna sweeps are ``slow`` (``make test-slow``); ``make test`` keeps the joblib one.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import psutil
import pytest
import yaml
from hydra import compose, initialize_config_dir
from hydra.core.plugins import Plugins

from dcomm.cli import CONF_DIR
from dcomm.config import register_schemas

REPO = Path(__file__).resolve().parents[1]
JOBS = ["channel=discrete", "channel.levels=16,8", "seed=0,1", "train.epochs=2", "train.patience=0", "train.threads=1",
        "train.log_every=0", "logger=csv", "model.heads=2"]
LOOPBACK = {"127.0.0.1", "::1", "::ffff:127.0.0.1"}


def _cmd(*args: str) -> list[str]:
    return [sys.executable, "-m", "dcomm.cli", *args]


def _env() -> dict[str, str]:
    return {**os.environ, "WANDB_MODE": "disabled", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
            "PYTHONPATH": os.pathsep.join(filter(None, [str(REPO), os.environ.get("PYTHONPATH")]))}


def _sweep(cwd: Path, *args: str) -> subprocess.CompletedProcess:
    cwd.mkdir(parents=True, exist_ok=True)
    proc = subprocess.run(_cmd(*args), cwd=cwd, env=_env(), capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    return proc


def _metrics(sweep_dir: Path) -> dict[str, dict]:
    """``{job folder: metrics.json}`` without timings (the only thing allowed to differ between launchers)."""
    out = {}
    for path in sorted(sweep_dir.glob("*/metrics.json")):
        metrics = json.loads(path.read_text())
        out[path.parent.name] = {k: v for k, v in metrics.items() if "seconds" not in k}
    return out


def _launchers(sweep_dir: Path) -> list[str]:
    """The launcher class each job's own ``.hydra/hydra.yaml`` records."""
    return [yaml.safe_load(p.read_text())["hydra"]["launcher"]["_target_"].rsplit(".", 1)[1]
            for p in sorted(sweep_dir.glob("*/.hydra/hydra.yaml"))]


@pytest.fixture(scope="module")
def data_args(tmp_path_factory, seed_dir) -> list[str]:
    return [f"data.root={tmp_path_factory.mktemp('data')}", f"data.seed_dir={seed_dir}"]


@pytest.fixture(scope="module")
def local_metrics(tmp_path_factory, data_args, dcomm_main_in) -> dict[str, dict]:
    """The reference: the sweep with Hydra's basic launcher, in-process (also processes Cora once under data.root)."""
    tmp = tmp_path_factory.mktemp("local")
    proc = dcomm_main_in(tmp / "cwd", "-m", "launcher=local", *JOBS, *data_args, f"hydra.sweep.dir={tmp / 'sweep'}")
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert _launchers(tmp / "sweep") == ["BasicLauncher"] * 4
    return _metrics(tmp / "sweep")


# -- configs: each option composes to its plugin ----------------------------------------------------------
@pytest.mark.parametrize(
    "launcher, target",
    [
        ("local", "hydra._internal.core_plugins.basic_launcher.BasicLauncher"),
        ("joblib", "hydra_plugins.hydra_joblib_launcher.joblib_launcher.JoblibLauncher"),
        ("ray", "hydra_plugins.hydra_ray_launcher.ray_launcher.RayLauncher"),
        ("slurm", "hydra_plugins.hydra_submitit_launcher.submitit_launcher.SlurmLauncher"),
    ],
)
def test_launcher_option_selects_the_installed_plugin(launcher, target):
    register_schemas()
    with initialize_config_dir(str(CONF_DIR), version_base="1.3"):
        cfg = compose("config", overrides=[f"launcher={launcher}"], return_hydra_config=True)
    assert cfg.hydra.launcher._target_ == target
    assert target in Plugins.instance().class_name_to_class  # the plugin is installed and registered
    assert "launcher" not in cfg  # the group only configures Hydra
    settings = {"joblib": ("n_jobs", 2), "slurm": ("timeout_min", 60)}
    if launcher in settings:
        key, value = settings[launcher]
        assert cfg.hydra.launcher[key] == value
    if launcher == "ray":
        assert cfg.hydra.launcher.ray.init._node_ip_address == "127.0.0.1"
        assert cfg.hydra.launcher.ray.init.include_dashboard is False
        assert cfg.hydra.callbacks.ray_local._target_ == "dcomm.launchers.RayLocal"


def test_ray_callback_joins_a_cluster_without_local_settings(monkeypatch):
    import ray._private.ray_constants as ray_constants

    from dcomm.launchers import LOCAL_ONLY, RayLocal

    for key in ("RAY_USAGE_STATS_ENABLED", "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"):
        monkeypatch.delenv(key, raising=False)
    register_schemas()
    with initialize_config_dir(str(CONF_DIR), version_base="1.3"):
        cfg = compose("config", overrides=["launcher=ray", "hydra.launcher.ray.init.address=ray://head:10001"],
                      return_hydra_config=True)
    before = ray_constants.ENABLE_RAY_CLUSTER
    RayLocal().on_multirun_start(config=cfg)
    init = cfg.hydra.launcher.ray.init
    assert init.address == "ray://head:10001"
    assert {k: init[k] for k in LOCAL_ONLY} == dict.fromkeys(LOCAL_ONLY)
    assert os.environ["RAY_USAGE_STATS_ENABLED"] == "0"
    assert "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER" not in os.environ  # a cluster keeps its own addresses
    assert ray_constants.ENABLE_RAY_CLUSTER == before


def test_unknown_launcher_is_one_line(tmp_path, dcomm_main, assert_nothing_written):
    """In-process (dcomm.cli.main, as ``dcomm`` runs it): the pre-flight names the allowed launchers."""
    proc = dcomm_main("-m", "launcher=nope", f"hydra.sweep.dir={tmp_path / 'sweep'}", run_dir=False)
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [
        "dcomm: error: launcher=nope: no such option -- allowed launcher: joblib, local, ray, slurm"]
    assert_nothing_written(tmp_path)  # no sweep dir, no data, nothing in the working directory


def test_joblib_without_jobs_is_one_line(tmp_path, dcomm_main, assert_one_line_error, assert_nothing_written):
    """``hydra.launcher.n_jobs=0`` ended in joblib's traceback once the sweep had started: the pre-flight says it."""
    proc = dcomm_main("-m", "task=cora", "launcher=joblib", "hydra.launcher.n_jobs=0", "seed=0,1",
                      f"hydra.sweep.dir={tmp_path / 'sweep'}", run_dir=False)
    assert proc.returncode == 2
    assert assert_one_line_error(proc) == ("dcomm: error: hydra.launcher.n_jobs must be a non-zero integer "
                                           "(jobs at once; -1: one per CPU core), got 0")
    assert_nothing_written(tmp_path)


def test_joblib_n_jobs_may_count_from_the_cores():
    """joblib's negative n_jobs (-1: one job per core, conf/launcher/joblib.yaml) passes; other launchers have none."""
    from dcomm.launchers import LauncherError, check_launcher

    register_schemas()
    with initialize_config_dir(str(CONF_DIR), version_base="1.3"):
        configs = {n: compose("config", overrides=["launcher=joblib", f"hydra.launcher.n_jobs={n}"],
                              return_hydra_config=True) for n in (-1, -3, 1, 0)}
        local = compose("config", overrides=["launcher=local"], return_hydra_config=True)
    for n in (-1, -3, 1):
        check_launcher(configs[n])
    check_launcher(local)
    with pytest.raises(LauncherError, match="got 0"):
        check_launcher(configs[0])


# -- real sweeps ----------------------------------------------------------------------------------------
def test_local_sweep_runs_the_four_jobs(local_metrics):
    assert sorted(local_metrics) == [
        "0_channel.levels=16,channel=discrete,model.heads=2,seed=0,train.epochs=2,train.log_every=0,train.patience=0,"
        "train.threads=1",
        "1_channel.levels=16,channel=discrete,model.heads=2,seed=1,train.epochs=2,train.log_every=0,train.patience=0,"
        "train.threads=1",
        "2_channel.levels=8,channel=discrete,model.heads=2,seed=0,train.epochs=2,train.log_every=0,train.patience=0,"
        "train.threads=1",
        "3_channel.levels=8,channel=discrete,model.heads=2,seed=1,train.epochs=2,train.log_every=0,train.patience=0,"
        "train.threads=1",
    ]
    assert [(m["levels"], m["seed"], m["epochs_run"]) for m in local_metrics.values()] == [
        (16, 0, 2), (16, 1, 2), (8, 0, 2), (8, 1, 2)]


@pytest.mark.slow  # two worker processes import everything; make test runs the same jobs on the local launcher
# (test_local_sweep_runs_the_four_jobs) and checks joblib's settings (test_joblib_n_jobs_may_count_from_the_cores)
def test_joblib_sweep_equals_local(tmp_path, data_args, local_metrics, dcomm_main_in):
    """In-process (dcomm.cli.main, as ``dcomm`` runs it), the jobs in joblib's two worker processes; its
    workers are stopped afterwards (joblib keeps them for the next sweep of this process)."""
    from joblib.externals.loky import reusable_executor

    try:
        proc = dcomm_main_in(tmp_path / "cwd", "-m", "launcher=joblib", *JOBS, *data_args,
                             f"hydra.sweep.dir={tmp_path / 'sweep'}")
    finally:
        if reusable_executor._executor is not None:
            reusable_executor._executor.shutdown(wait=True)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    launched = [line for line in (proc.stdout + proc.stderr).splitlines() if "Joblib.Parallel(" in line]
    assert len(launched) == 1 and "n_jobs=2," in launched[0] and launched[0].endswith("is launching 4 jobs"), launched
    assert _launchers(tmp_path / "sweep") == ["JoblibLauncher"] * 4
    assert _metrics(tmp_path / "sweep") == local_metrics


def _ray_listeners(root: int, telemetry: dict[str, set[str | None]]) -> dict[int, tuple[str, set[str]]]:
    """``{pid: (name, listening addresses)}`` of the dcomm process and everything below it; adds
    each process's RAY_USAGE_STATS_ENABLED to ``telemetry[name]``. An empty environment (read in
    the instant of a process's exec, seen once on CI) is no reading and is skipped."""
    try:
        procs = [psutil.Process(root), *psutil.Process(root).children(recursive=True)]
    except psutil.NoSuchProcess:
        return {}
    out = {}
    for p in procs:
        try:
            addrs = {c.laddr.ip for c in p.net_connections(kind="inet") if c.status == psutil.CONN_LISTEN}
            out[p.pid] = (p.name(), addrs)
            env = p.environ()
            if env:
                telemetry.setdefault(p.name(), set()).add(env.get("RAY_USAGE_STATS_ENABLED"))
        except (psutil.NoSuchProcess, psutil.ZombieProcess, psutil.AccessDenied):
            pass
    return out


@pytest.fixture
def ray_temp_dir(tmp_path_factory):
    """Ray's session folder: under pytest's base temp if short enough (its socket paths must stay < 108 bytes)."""
    base = tmp_path_factory.getbasetemp()
    path = Path(tempfile.mkdtemp(prefix="ray", dir=base if len(str(base)) <= 28 else None))
    yield path
    if len(str(base)) > 28:
        import shutil

        shutil.rmtree(path, ignore_errors=True)


@pytest.mark.slow  # Ray's servers and workers start and stop in it: the longest test of the suite
def test_ray_sweep_equals_local_on_localhost_and_stops(tmp_path, data_args, local_metrics, ray_temp_dir):
    (tmp_path / "cwd").mkdir()
    cmd = _cmd("-m", "launcher=ray", *JOBS, *data_args, f"hydra.sweep.dir={tmp_path / 'sweep'}",
               f"hydra.launcher.ray.init._temp_dir={ray_temp_dir}")
    env = {k: v for k, v in _env().items() if k not in ("RAY_USAGE_STATS_ENABLED", "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER")}
    with open(tmp_path / "out.log", "w") as log:
        proc = subprocess.Popen(cmd, cwd=tmp_path / "cwd", env=env, stdout=log, stderr=subprocess.STDOUT)
        seen: dict[int, tuple[str, set[str]]] = {}
        telemetry: dict[str, set[str | None]] = {}
        deadline = time.monotonic() + 300
        while proc.poll() is None and time.monotonic() < deadline:
            for pid, (name, addrs) in _ray_listeners(proc.pid, telemetry).items():
                seen[pid] = (name, seen.get(pid, (name, set()))[1] | addrs)
            time.sleep(0.2)
        if proc.poll() is None:
            proc.kill()
        rc = proc.wait()
    out = (tmp_path / "out.log").read_text()
    assert rc == 0, out[-4000:]

    listening = {name for name, addrs in seen.values() if addrs}
    assert {"raylet", "gcs_server"} <= listening, seen  # the sampling saw Ray's servers up
    outward = {(pid, name): addrs - LOOPBACK for pid, (name, addrs) in seen.items() if addrs - LOOPBACK}
    assert outward == {}, outward
    assert telemetry["raylet"] == telemetry["gcs_server"] == {"0"}, telemetry  # usage stats off (unset in the test's env)
    # Ray was shut down with the sweep: none of its processes, nothing using its session folder, is left
    left = [p for p in map(_alive, seen) if p is not None]
    assert left == [], left
    assert [p.info["pid"] for p in psutil.process_iter(["pid", "cmdline"])
            if str(ray_temp_dir) in " ".join(p.info["cmdline"] or [])] == []
    assert "shutting Ray down" in out
    assert _launchers(tmp_path / "sweep") == ["RayLauncher"] * 4
    assert _metrics(tmp_path / "sweep") == local_metrics


def _alive(pid: int, timeout: float = 10.0) -> psutil.Process | None:
    """The process if it is still running after ``timeout`` seconds (Ray's shutdown kills asynchronously)."""
    try:
        p = psutil.Process(pid)
        p.wait(timeout)
    except (psutil.NoSuchProcess, psutil.TimeoutExpired, ChildProcessError):
        pass
    try:
        p = psutil.Process(pid)
        return None if p.status() == psutil.STATUS_ZOMBIE else p
    except psutil.NoSuchProcess:
        return None


@pytest.mark.slow
def test_optuna_pareto_front_equals_the_runs_metrics(tmp_path, data_args, local_metrics):
    # local_metrics: data.root is processed already
    sweep = tmp_path / "sweep"
    _sweep(tmp_path / "cwd", "experiment=cora_optuna", "hydra.sweeper.n_trials=4", "train.epochs=5",
           "loss.delay=1", "loss.ramp=1",
           "train.patience=0", "train.threads=1", "train.log_every=0", *data_args, f"hydra.sweep.dir={sweep}")
    runs = []
    for path in sorted(sweep.glob("*/metrics.json")):
        overrides = dict(o.split("=", 1) for o in yaml.safe_load((path.parent / ".hydra" / "overrides.yaml").read_text()))
        metrics = json.loads(path.read_text())
        assert metrics["lam"] == float(overrides["loss.lam"]) and metrics["levels"] == int(overrides["channel.levels"])
        assert metrics["config"]["model"]["receiver_offset"] == 0.0 and metrics["best_epoch"] >= 0
        runs.append(((float(overrides["loss.lam"]), int(overrides["channel.levels"])),
                     (metrics["val_acc"], metrics["expected_bits_per_edge"])))
    assert len(runs) == 4 and len({params for params, _ in runs}) == 4
    results = yaml.safe_load((sweep / "optimization_results.yaml").read_text())
    front = {(s["params"]["loss.lam"], s["params"]["channel.levels"]): tuple(s["values"]) for s in results["solutions"]}
    by_params = dict(runs)
    assert all(front[p] == by_params[p] for p in front)  # each Pareto point is that run's metrics.json

    def dominated(v):  # maximize val_acc, minimize bits
        return any(w[0] >= v[0] and w[1] <= v[1] and w != v for _, w in runs)

    assert set(front) == {p for p, v in runs if not dominated(v)}
