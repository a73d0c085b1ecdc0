"""Shared fixtures: the Cora data, the raw seed folder, composed configs, the ``dcomm`` subprocess environment.

The test tree mirrors the package (``tests/channels/test_discrete.py`` tests ``dcomm/channels/discrete.py``,
...); file basenames are unique across folders (pytest's default import mode, no ``__init__.py``).
"""

from __future__ import annotations

import contextlib
import io
import logging
import os
import subprocess
import sys
from collections import Counter
from pathlib import Path

import pytest
from hypothesis import settings

from composing import compose_config

os.environ.setdefault("WANDB_MODE", "disabled")
if os.environ.get("PYTEST_XDIST_WORKER"):  # `make test` runs two workers on two cores: one torch thread each
    import torch

    torch.set_num_threads(1)

REPO = Path(__file__).resolve().parents[1]

# CPU seconds a test module takes in a `make test` worker, its subprocesses included (measured, rounded:
# user + system time of the worker and the children it waited for, per test, summed per file; measured
# beside a 2-job background sweep, which inflates them alike: only their order matters), for modules
# far slower than their number of tests says: real runs, sweeps, composing, subprocesses. `make test`
# (pytest-xdist, a file per worker) starts the heaviest modules first, so that no worker is left running
# one long module at the end while the other idles; a module not listed counts 0.3 s per test.
MODULE_SECONDS = {"test_sweeps.py": 61, "test_launchers.py": 42, "test_partitioned.py": 45, "test_runner.py": 28,
                  "test_deploy.py": 26,
                  "test_cora.py": 23, "test_sweeper_plugin.py": 22, "test_plugins.py": 20, "test_tracking.py": 20,
                  "test_model.py": 19, "test_vmas.py": 14, "test_document.py": 13, "test_cli.py": 11,
                  "test_distill.py": 9, "test_cora_deploy.py": 8, "test_cora_report.py": 8, "test_minibatch.py": 8,
                  "test_accounting.py": 6, "test_config.py": 5, "test_registry.py": 5, "test_memory.py": 4}

# CI runs the same hypothesis examples every time (a failure there is reproducible, never luck);
# a local run explores new ones.
settings.register_profile("ci", derandomize=True, print_blob=True)
if os.environ.get("CI"):
    settings.load_profile("ci")


def pytest_configure(config):
    # xdist would order the files by their number of tests instead (its --loadscope-reorder, on by default)
    if hasattr(config.option, "loadscopereorder"):
        config.option.loadscopereorder = False


def pytest_collection_modifyitems(config, items):
    """Modules heaviest first (:data:`MODULE_SECONDS`), each module's tests together and in their order."""
    counts = Counter(item.path for item in items)
    modules = sorted(counts, key=lambda path: -MODULE_SECONDS.get(path.name, 0.3 * counts[path]))
    rank = {path: i for i, path in enumerate(modules)}
    items.sort(key=lambda item: rank[item.path])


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


@pytest.fixture(scope="session")
def shared_data_root(tmp_path_factory) -> Path:
    """One data root for the in-process runs of a worker's session: the Planetoid files are copied and
    processed once, not once per test (a test that checks what is written there passes its own root)."""
    return tmp_path_factory.mktemp("data")


@pytest.fixture
def compose(shared_data_root):
    """``compose(*overrides)``: each group's config object (:func:`dcomm.config.to_objects`), composed
    like the command line with the session's data root (``shared_data_root``); a later override of a
    key replaces an earlier one (so a test can add to a base list, or give its own ``data.root``)."""
    from dcomm.config import to_objects

    def make(*overrides: str) -> dict:
        merged = {o.split("=", 1)[0]: o for o in [f"data.root={shared_data_root}", *overrides]}
        return to_objects(compose_config(*merged.values()))

    return make


@pytest.fixture
def interrupt(monkeypatch):
    """``interrupt(owner, name, at_call)``: make ``owner.name`` raise KeyboardInterrupt (a Ctrl-C) at its
    ``at_call``-th call (``monkeypatch.undo()`` lifts it)."""

    def patch(owner, name: str, at_call: int) -> None:
        real, calls = getattr(owner, name), [0]

        def wrapped(*args, **kwargs):
            calls[0] += 1
            if calls[0] == at_call:
                raise KeyboardInterrupt
            return real(*args, **kwargs)

        monkeypatch.setattr(owner, name, wrapped)

    return patch


@pytest.fixture
def cli_env() -> dict[str, str]:
    """The environment of a ``python -m dcomm.cli`` subprocess: one thread, wandb off, this checkout first."""
    return {**os.environ, "WANDB_MODE": "disabled", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
            "PYTHONPATH": os.pathsep.join(filter(None, [str(REPO), os.environ.get("PYTHONPATH")]))}


@pytest.fixture
def dcomm_cmd():
    """``dcomm_cmd(*args)``: the command line of the ``dcomm`` CLI as a subprocess of this interpreter."""
    return lambda *args: [sys.executable, "-m", "dcomm.cli", *args]


@pytest.fixture
def compose_cfg():
    """``compose_cfg(*overrides, hydra=False)``: the composed DictConfig (no data root set)."""
    return compose_config


@pytest.fixture
def dcomm(tmp_path, dcomm_cmd, cli_env):
    """``dcomm(*args, run_dir=True)``: the real command as a subprocess in ``tmp/cwd``, outputs and data under tmp."""

    def call(*args: str, run_dir: bool = True) -> subprocess.CompletedProcess:
        cwd = tmp_path / "cwd"
        cwd.mkdir(exist_ok=True)
        cmd = dcomm_cmd(*args)
        if run_dir:
            cmd.append(f"hydra.run.dir={tmp_path}/run")
        if not any(a.startswith("data.root=") for a in args):
            cmd.append(f"data.root={tmp_path}/data")
        return subprocess.run(cmd, cwd=cwd, env=cli_env, capture_output=True, text=True, timeout=180)

    return call


def _logging_state() -> list[tuple]:
    loggers = [logging.root, *(lg for lg in logging.root.manager.loggerDict.values() if isinstance(lg, logging.Logger))]
    return [(lg, lg.handlers[:], lg.level, lg.propagate, lg.disabled) for lg in loggers]


def _restore_logging(state: list[tuple]) -> None:
    """Undo what Hydra's job logging configured in this process (its console and file handlers)."""
    known = {id(lg) for lg, *_ in state}
    for lg in logging.root.manager.loggerDict.values():  # loggers the run created: no handlers of their own
        if isinstance(lg, logging.Logger) and id(lg) not in known:
            state.append((lg, [], logging.NOTSET, True, False))
    for lg, handlers, level, propagate, disabled in state:
        for handler in lg.handlers:
            if handler not in handlers:
                handler.close()
        lg.handlers[:] = handlers
        lg.setLevel(level)
        lg.propagate, lg.disabled = propagate, disabled


def _call_main(mp: pytest.MonkeyPatch, cwd: Path, argv: list[str], readouterr) -> subprocess.CompletedProcess:
    """:func:`dcomm.cli.main` with ``argv`` in ``cwd``; ``mp`` records the environment variables main sets
    and the working directory (undone with it), Hydra's job logging is undone here; ``readouterr()``
    returns and clears what was printed."""
    from dcomm.cli import main
    from dcomm.tracking import TELEMETRY_OFF

    cwd.mkdir(parents=True, exist_ok=True)
    for key in TELEMETRY_OFF:  # main() sets them where unset; keep this process's environment as it was
        mp.setenv(key, "")  # (recorded, so that monkeypatch restores or removes it)
        mp.delenv(key)
    mp.chdir(cwd)
    mp.setattr(sys, "argv", argv)
    readouterr()
    logs = _logging_state()
    code: int | str | None = 0
    try:
        main()  # an error must end in sys.exit, never in an exception (a traceback)
    except SystemExit as exc:
        code = exc.code
    finally:
        _restore_logging(logs)
    out, err = readouterr()
    return subprocess.CompletedProcess(argv, 0 if code is None else code, out, err)


@pytest.fixture
def dcomm_main(tmp_path, monkeypatch, capsys):
    """``dcomm_main(*args)``: :func:`dcomm.cli.main` in-process, in ``tmp/cwd``, as the ``dcomm`` command runs
    it (an error of the pre-flight or of a job, ``--help``, a run or sweep on the local launcher); returns a
    CompletedProcess-like result (exit code 0 where main returns). What Hydra's job logging configured
    (a run's log file, its console handler) and the environment variables main sets are undone."""

    def call(*args: str, run_dir: bool = True) -> subprocess.CompletedProcess:
        argv = ["dcomm", *args]
        if run_dir:
            argv.append(f"hydra.run.dir={tmp_path}/run")
        if not any(a.startswith("data.root=") for a in args):
            argv.append(f"data.root={tmp_path}/data")
        return _call_main(monkeypatch, tmp_path / "cwd", argv, capsys.readouterr)

    return call


class _Output:
    """What was printed while :meth:`redirect` was active (a module-scoped capsys)."""

    def __init__(self) -> None:
        self.out, self.err = io.StringIO(), io.StringIO()

    def readouterr(self) -> tuple[str, str]:
        got = self.out.getvalue(), self.err.getvalue()
        for buf in (self.out, self.err):
            buf.seek(0)
            buf.truncate()
        return got


@pytest.fixture(scope="session")
def dcomm_main_in():
    """``dcomm_main_in(cwd, *args)``: :func:`dcomm.cli.main` in-process like ``dcomm_main``, for a module-scoped
    fixture that shares one real run or sweep between tests: in ``cwd``, with ``args`` as given (no run
    dir or data root added), output captured in memory, the call's environment and working directory
    restored after it."""

    def call(cwd: Path, *args: str) -> subprocess.CompletedProcess:
        output = _Output()
        with pytest.MonkeyPatch.context() as mp, contextlib.redirect_stdout(output.out), \
                contextlib.redirect_stderr(output.err):
            return _call_main(mp, cwd, ["dcomm", *args], output.readouterr)

    return call


def _one_line_error(proc: subprocess.CompletedProcess, *needles: str) -> str:
    out = proc.stdout + proc.stderr
    assert proc.returncode != 0, out
    assert "Traceback" not in out, out
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, f"expected one stderr line, got {len(lines)}:\n{proc.stderr}"
    line = lines[0]
    assert line.startswith("dcomm: error: "), line
    for needle in needles:
        assert needle in line, f"{needle!r} not in {line!r}"
    return line


def _nothing_written(tmp: Path) -> None:
    assert not (tmp / "run").exists()
    assert not (tmp / "sweep").exists()
    assert not (tmp / "data").exists()  # pre-flight fails before copying any data
    assert list((tmp / "cwd").iterdir()) == []  # no stray outputs/ (Hydra's default dirs)


@pytest.fixture
def assert_one_line_error():
    """``assert_one_line_error(proc, *needles)``: a failed command said one stderr line
    ``dcomm: error: ...`` holding every needle, and no traceback; returns the line."""
    return _one_line_error


@pytest.fixture
def assert_nothing_written():
    """``assert_nothing_written(tmp)``: no run, sweep or data folder under ``tmp``, nothing in ``tmp/cwd``."""
    return _nothing_written


@pytest.fixture
def gloo_ranks(tmp_path):
    """``gloo_ranks(world, work, **wire_kwargs)``: ``work(wire)`` on each rank of a gloo world on 127.0.0.1
    (:class:`dcomm.link.gloo.GlooWire`, built with ``wire_kwargs``), one thread each; their results by rank
    (a rank's error re-raised)."""
    import threading

    from dcomm.link.gloo import GlooWire

    def run(world: int, work, **wire_kwargs):
        out, errors = {}, []

        def one(rank: int) -> None:
            try:
                wire = GlooWire(str(tmp_path / "store"), rank, world, timeout_s=30, **wire_kwargs)
                try:
                    out[rank] = work(wire)
                finally:
                    wire.close()
            except BaseException as exc:  # noqa: BLE001  (re-raised in the test's thread)
                errors.append(exc)

        threads = [threading.Thread(target=one, args=(r,)) for r in range(world)]
        for t in threads:
            t.start()
        for t in threads:
            t.join(60)
        if errors:
            raise errors[0]
        return out

    return run
