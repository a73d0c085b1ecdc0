"""The ``dcomm`` command: a Hydra app with a pre-flight that turns config mistakes into one line.

This module imports no torch, TorchRL or PyG of its own: ``dcomm --help`` and a refused command line
pay only for the components registered to compose the config (:data:`dcomm.registry.BUILTIN`); the
runner, checkpoints and run records are imported by the job (:func:`run_job`).
"""

from __future__ import annotations

import contextlib
import io
import json
import logging
import os
import shutil
import string
import sys
from pathlib import Path
from typing import Any

import hydra
from omegaconf import DictConfig

from dcomm.config import CONF_DIR, ConfigError, register_schemas, to_objects
from dcomm.data import DataError
from dcomm.sweeps import SweepError, is_multirun, sweep_configs
from dcomm.tracking import disable_telemetry

log = logging.getLogger("dcomm")
_FLAGS_WITH_VALUE = {"--config-path", "-cp", "--config-name", "-cn", "--config-dir", "-cd", "--cfg", "-c",
                     "--package", "-p", "--info", "-i", "--experimental-rerun"}


class UserError(Exception):
    """A mistake in the command line, config or data: reported as one line, exit code 2."""


def _overrides(argv: list[str]) -> list[str]:
    out, skip = [], False
    for arg in argv:
        if skip:
            skip = False
        elif arg in _FLAGS_WITH_VALUE:
            skip = True
        elif not arg.startswith("-"):
            out.append(arg)
    return out


def explain_config_error(exc: BaseException) -> str:
    """One line from a Hydra/OmegaConf composition error."""
    cause = exc.__cause__ or exc
    key = getattr(cause, "full_key", None)
    lines = [line.strip() for line in str(cause).strip().splitlines() if line.strip()]
    first = lines[0] if lines else type(cause).__name__
    if first.endswith(":") and len(lines) > 1:  # "In 'arm/x': ... while composing config:" + the cause
        first = f"{first} {lines[1]}"
    missing = getattr(exc, "missing_cfg_file", None)
    if missing and "/" in missing:  # MissingConfigException for a group option, e.g. channel=nope
        group, choice = missing.rsplit("/", 1)
        options = [o for o in getattr(exc, "options", None) or [] if not o.endswith("_schema")]
        allowed = ", ".join(options) if options else "(this group has no options)"
        return f"{group}={choice}: no such option -- allowed {group}: {allowed}"
    if key:
        return f"{key}: {first}"
    return first


def preflight(argv: list[str]) -> None:
    """Compose every value of every sweep (command line and preset, see dcomm.sweeps) and check it,
    before Hydra writes anything."""
    from hydra import compose, initialize_config_dir

    def compose_or_explain(overrides: list[str]) -> DictConfig:
        try:
            return compose("config", overrides=overrides, return_hydra_config=True)
        except Exception as exc:
            raise UserError(explain_config_error(exc)) from exc

    def check(cfg: DictConfig) -> None:
        try:
            objs = to_objects(cfg)
        except ConfigError as exc:
            raise UserError(str(exc)) from exc
        if hasattr(type(objs["task"]), "prepare"):
            prepares.setdefault(repr((objs["task"], objs.get("data"))), (objs["task"], objs.get("data")))

    register_schemas()
    prepares: dict[str, tuple] = {}  # ordered set of (task config, data config) that need data
    with initialize_config_dir(str(CONF_DIR), version_base="1.3"):
        try:
            multirun = bool({"-m", "--multirun"} & set(argv))
            configs = sweep_configs(_overrides(argv), compose_or_explain, multirun, check)
        except SweepError as exc:
            raise UserError(str(exc)) from exc
    # Data last: a bad config in any sweep variant fails before anything is copied under data.root.
    # A sweep also processes the data here, once: parallel jobs (joblib, ray) would otherwise each
    # write the processed files into the same folder at the same time.
    processed = multirun or any(is_multirun(c) for c in configs)
    for task, data in prepares.values():
        try:
            task.prepare(data, processed)
        except (DataError, OSError) as exc:
            raise UserError(str(exc)) from exc


def app_help(argv: list[str]) -> str | None:
    """The text of ``dcomm --help [overrides]``, as Hydra's ``--help`` prints it, or None where Hydra
    must print it (flags that change the config search, a template with Hydra's ``$`` placeholders).

    Hydra fills its template's ``$APP_CONFIG_GROUPS``, ``$HYDRA_CONFIG_GROUPS``, ``$FLAGS_HELP`` and
    ``$CONFIG`` even where the template uses none of them; listing the groups copies the whole config
    repository once per group, seconds of CPU. dcomm's template (``conf/hydra/help/dcomm.yaml``) lists
    the groups itself, so this composes the config once and prints the template.
    """
    from hydra import compose, initialize_config_dir
    from hydra._internal.utils import get_args_parser
    from hydra.core.hydra_config import HydraConfig

    try:
        with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
            args = get_args_parser().parse_args(argv)  # argparse's message (or --version): Hydra's parser says it
    except SystemExit:
        return None
    if not args.help or any(getattr(args, k, None) is not None for k in
                            ("config_path", "config_name", "config_dir", "experimental_rerun")):
        return None
    with initialize_config_dir(str(CONF_DIR), version_base="1.3", job_name=Path(__file__).stem):  # Hydra's name
        try:
            cfg = compose("config", overrides=list(args.overrides), return_hydra_config=True)
        except Exception as exc:
            raise UserError(explain_config_error(exc)) from exc
        hydra_config = HydraConfig.instance()
        before = hydra_config.cfg
        hydra_config.set_config(cfg)  # as Hydra's --help does, for a template's ${hydra:...}
        try:
            template = string.Template(str(cfg.hydra.help.template))
        finally:
            hydra_config.cfg = before
    if any(m.group("named") or m.group("braced") for m in template.pattern.finditer(template.template)):
        return None
    return template.substitute({})


def _output_dir() -> Path:
    from hydra.core.hydra_config import HydraConfig

    return Path(HydraConfig.get().runtime.output_dir)


def objective_values(metrics: dict[str, Any], objectives: list[str] | None) -> Any:
    """What the task function returns: the whole dict, or the named metrics for an optimizing sweeper."""
    if not objectives:
        return metrics
    missing = [k for k in objectives if k not in metrics]
    if missing:
        raise ConfigError(f"objectives: {', '.join(missing)} not in this task's metrics "
                          f"(available: {', '.join(sorted(k for k, v in metrics.items() if isinstance(v, (int, float))))})")
    return [float(metrics[k]) for k in objectives]


def _remove_if_new(run_dir: Path) -> None:
    """Remove ``run_dir`` if it holds only what this launch wrote before failing (never a run's work)."""
    from dcomm.runs import RUN_INFO

    if run_dir.is_dir() and all(p.name in (".hydra", RUN_INFO) or p.suffix == ".log" for p in run_dir.iterdir()):
        shutil.rmtree(run_dir, ignore_errors=True)
        with contextlib.suppress(OSError):
            run_dir.parent.rmdir()  # a date folder that only this launch created (rmdir: only if empty)


def run_job(cfg: DictConfig) -> Any:
    """Hydra's task function: validate, skip / resume / start the run (dcomm.runs), run it (dcomm.runner)."""
    from dcomm.checkpoint import CheckpointError
    from dcomm.link.watchdog import LostRank
    from dcomm.memory import keep_freed_memory
    from dcomm.runner import Experiment, summary
    from dcomm.runs import ResumeError, start_job

    keep_freed_memory()  # in every process that runs a job (local, joblib or Ray worker)
    out_dir = run_dir = _output_dir()
    try:
        register_schemas()  # a launcher's worker process loads the plugins too
        objs = to_objects(cfg)
        job = start_job(cfg, out_dir)
        run_dir = job.run_dir
        if job.action == "skip":
            metrics = json.loads((run_dir / "metrics.json").read_text())
        else:
            metrics = Experiment(objs, run_dir, int(cfg.seed), resume=job.action == "resume", info=job.info,
                                 progress=cfg.get("progress")).run()
    except (ConfigError, DataError, ResumeError, CheckpointError) as exc:
        _remove_if_new(run_dir)
        sys.stderr.write(f"dcomm: error: {exc}\n")
        sys.exit(2)
    except LostRank as exc:  # the run dir stays: resume=true continues from its last checkpoint
        sys.stderr.write(f"dcomm: error: {exc}\n")
        sys.exit(1)
    log.info("%s -> %s", summary(str(metrics.get("task")), metrics), run_dir)
    try:
        return objective_values(metrics, list(cfg.objectives) if cfg.get("objectives") else None)
    except ConfigError as exc:
        sys.stderr.write(f"dcomm: error: {exc}\n")
        sys.exit(2)


@hydra.main(config_path=str(CONF_DIR), config_name="config", version_base="1.3")
def _hydra_main(cfg: DictConfig) -> Any:
    return run_job(cfg)


def main() -> None:
    """Entry point of the ``dcomm`` console script."""
    disable_telemetry()
    try:
        register_schemas()
    except ImportError as exc:  # a DCOMM_PLUGINS module or entry point that does not import
        sys.stderr.write(f"dcomm: error: {exc}\n")
        sys.exit(2)
    argv = sys.argv[1:]
    try:
        if any(a in ("--help", "-h") for a in argv):
            text = app_help(argv)
            if text is not None:
                try:
                    print(text, flush=True)
                except BrokenPipeError:  # dcomm --help | head: the reader has what it wanted
                    os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
                sys.exit(0)
        elif not any(a in ("--hydra-help", "--cfg", "-c", "--info", "-i") for a in argv):
            preflight(argv)
    except UserError as exc:
        sys.stderr.write(f"dcomm: error: {exc}\n")
        sys.exit(2)
    _hydra_main()


if __name__ == "__main__":
    main()
