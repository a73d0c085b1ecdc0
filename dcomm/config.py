"""Config groups from the registries: schemas into Hydra's ConfigStore, composed configs into objects.

Every registered option (:mod:`dcomm.registry`) is stored as ``<group>/<name>_schema``; a group's
YAML (``conf/<group>/<name>.yaml``) pulls its schema through its defaults list and holds the
commented defaults. An option without a YAML file (a plugin's) whose config dataclass has a default
for every field is stored as the option itself. This module knows no component by name.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any, Callable, Mapping

from hydra.core.config_store import ConfigStore
from omegaconf import DictConfig, OmegaConf

from dcomm.registry import CONFIG_DIRS, REGISTRIES, load_plugins

CONF_DIR = Path(__file__).resolve().parents[1] / "conf"
# Top-level keys of conf/config.yaml that drive the run lifecycle (dcomm/runs.py, dcomm/runner.py).
SWITCHES = ("resume", "progress")
# Keys of a group that say how a run is executed, not what it computes (dropped from its identity).
RUN_KEYS = ("threads", "checkpoint_every", "log_every")
NOT_RESULTS = ("data", "logger", "hydra")  # groups that never change what a run computes


class ConfigError(ValueError):
    """A config value that is out of range or inconsistent; the message names the key."""


def _has_defaults(config: type) -> bool:
    return all(f.default is not dataclasses.MISSING or f.default_factory is not dataclasses.MISSING
               for f in dataclasses.fields(config))


# (group, name) -> (what was stored, Hydra's node of it): register_schemas stores each schema once
_STORED: dict[tuple[str, str], tuple[Any, Any]] = {}


def _store(cs: ConfigStore, group: str, name: str, source: Any, node: Callable[[], Any],
           package: str | None = None) -> None:
    """``cs.store`` unless the store still holds the node this stored from the same ``source`` (a config
    dataclass, a YAML file's path and modification time): storing converts the node (OmegaConf.structured),
    a tenth of every compose when done each time."""
    held = cs.repo.get(group, {}).get(f"{name}.yaml")
    done = _STORED.get((group, name))
    if done is not None and done[0] == source and held is done[1]:
        return
    cs.store(group=group, name=name, node=node(), package=package)
    _STORED[group, name] = (source, cs.repo[group][f"{name}.yaml"])


def _schema_node(config: type) -> Any:
    """The schema of ``config`` for Hydra's store: its dataclass, or, where a field is open (its metadata
    says ``open=True``: a mapping of keyword arguments handed on as they are, ``env.kwargs``), its
    structured node with that field's struct flag off, so ``env.kwargs.n_agents=4`` needs no ``+``."""
    open_fields = [f.name for f in dataclasses.fields(config) if f.metadata.get("open")]
    if not open_fields:
        return config
    node = OmegaConf.structured(config)
    for name in open_fields:
        OmegaConf.set_struct(node[name], False)
    return node


def register_schemas() -> None:
    """Load the plugins and store every registered schema (idempotent; what is stored already is not stored again)."""
    load_plugins()
    OmegaConf.register_new_resolver("dcomm_groups", groups_help, replace=True)
    cs = ConfigStore.instance()
    for group, reg in REGISTRIES.items():
        for name, entry in reg.entries.items():
            _store(cs, group, f"{name}_schema", entry.config, lambda c=entry.config: _schema_node(c))
            if not (CONF_DIR / group / f"{name}.yaml").is_file() and _has_defaults(entry.config):
                _store(cs, group, name, entry.config, lambda c=entry.config: _schema_node(c))
    for root in CONFIG_DIRS:
        for path in sorted(root.glob("*/*.yaml")):
            stat = path.stat()
            _store(cs, path.parent.name, path.stem, (path, stat.st_mtime_ns, stat.st_size),
                   lambda path=path: OmegaConf.load(path), package=_package(path))


# What each config group is, for ``dcomm --help`` (conf/hydra/help/dcomm.yaml: ${dcomm_groups:}).
GROUP_HELP = {"task": "what is learned", "channel": "how messages travel", "loss": "task loss + lam x length",
              "model": "sender/receiver network", "train": "optimizer and schedule", "env": "RL environment", "faults": "link faults in training",
              "teacher": "distillation target (graph task)",
              "arm": "named key combination", "logger": "run tracking", "launcher": "how sweep jobs run",
              "experiment": "sweep preset"}


def group_options() -> dict[str, list[str]]:
    """Every selectable option of every config group: ``conf/`` and plugins' YAML files, and
    registered options stored without a file (``_schema`` entries are not options)."""
    out: dict[str, set[str]] = {}
    for root in (CONF_DIR, *CONFIG_DIRS):
        for path in root.glob("*/*.yaml"):
            if path.parent.name != "hydra":
                out.setdefault(path.parent.name, set()).add(path.stem)
    for group, reg in REGISTRIES.items():
        for name, entry in reg.entries.items():
            if _has_defaults(entry.config):
                out.setdefault(group, set()).add(name)
    return {g: sorted(v) for g, v in sorted(out.items())}


def groups_help(*, _root_: Any) -> str:
    """The ``dcomm --help`` table of groups, options and what this command line selects."""
    choices = _root_.hydra.runtime.choices
    options = group_options()
    rows = [("group", "options", "what", "selected")]
    for group, names in options.items():
        shown = "the presets below" if group == "experiment" else ", ".join(names)
        rows.append((group, shown, GROUP_HELP.get(group, ""), str(choices.get(group))))
    widths = [max(len(r[i]) for r in rows) for i in range(3)]
    return "\n".join("  " + "  ".join(c.ljust(w) for c, w in zip(r[:3], widths)) + "  " + r[3] for r in rows)


def _package(path: Path) -> str | None:
    """The ``# @package`` header of a YAML option (Hydra reads it from files, not from stored nodes)."""
    for line in path.read_text().splitlines():
        if line.startswith("# @package"):
            return line.split("@package", 1)[1].strip()
        if line.strip() and not line.startswith("#"):
            break
    return None


def _check_top_level(cfg: DictConfig) -> None:
    for key in SWITCHES:
        value = cfg.get(key)
        if value is not None and not isinstance(value, bool):
            raise ConfigError(f"{key} must be true, false or null; got {value!r}")
    seed = cfg.get("seed")
    if isinstance(seed, bool) or not isinstance(seed, int):
        raise ConfigError(f"seed must be an integer, got {seed!r}")
    objectives = cfg.get("objectives")
    if objectives is not None and (isinstance(objectives, str) or not all(isinstance(o, str) for o in objectives)):
        raise ConfigError(f"objectives must be null or a list of metric names, got {objectives!r}")


def to_objects(cfg: DictConfig) -> dict[str, Any]:
    """Instantiate every group's dataclass (which runs its range checks); raise :class:`ConfigError`.

    Cross-group checks live in the task's config (``check(objs)``, a classmethod), run here too.
    """
    if isinstance(cfg, DictConfig):
        _check_top_level(cfg)
    out: dict[str, Any] = {}
    for group in cfg:
        node = cfg[group]
        if group == "hydra" or not isinstance(node, DictConfig):
            continue
        try:
            out[group] = OmegaConf.to_object(node) if OmegaConf.get_type(node) is not dict else node
        except ValueError as exc:
            raise ConfigError(str(exc)) from exc
        except Exception as exc:  # OmegaConf's MissingMandatoryValue, ValidationError, ...
            raise ConfigError(f"{group}: {str(exc).splitlines()[0]}") from exc
    task = out.get("task")
    check = getattr(type(task), "check", None)
    if check is not None:
        try:
            check(out)
        except ValueError as exc:
            raise ConfigError(str(exc)) from exc
    return out


def irrelevant_keys(group: str, values: Mapping[str, Any]) -> set[str]:
    """The keys of a group's ``values`` that change nothing there, as its config dataclass names them
    (``irrelevant_keys(values)``, e.g. the penalty schedule at ``lam = 0``); empty if it names none."""
    load_plugins()  # the config dataclasses name their irrelevant keys
    reg = REGISTRIES.get(group)
    entry = reg.entries.get(values.get("name")) if reg is not None else None
    hook = getattr(entry.config, "irrelevant_keys", None) if entry is not None else None
    return set(hook(values)) if hook is not None else set()


def effective_config(config: Mapping[str, Any]) -> dict[str, dict[str, Any]]:
    """What a run's results depend on: each group's values (a plain dict of the composed config, or of
    :func:`to_objects`' dataclasses) without :data:`RUN_KEYS` and without the keys its config
    dataclass names in ``irrelevant_keys(values)`` (e.g. the penalty schedule at ``lam = 0``).
    Top-level scalars (``seed``), :data:`NOT_RESULTS` groups and groups left with no key are left out."""
    out: dict[str, dict[str, Any]] = {}
    for group, values in config.items():
        if group in NOT_RESULTS or not isinstance(values, Mapping):
            continue
        values = dict(values)
        drop = set(RUN_KEYS) | irrelevant_keys(group, values)
        kept = {k: v for k, v in values.items() if k not in drop}
        if kept or not drop:  # a group all of whose keys change nothing (a perfect link) is left out
            out[group] = kept
    return out


def compose_objects(overrides: list[str]) -> dict[str, Any]:
    """The objects of ``dcomm <overrides>`` (:func:`to_objects`); no run is started. Inside a running
    Hydra app (a job composing another config, e.g. a teacher) it composes through the app's Hydra."""
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    register_schemas()
    if GlobalHydra.instance().is_initialized():
        return to_objects(compose("config", overrides=overrides))
    with initialize_config_dir(str(CONF_DIR), version_base="1.3"):
        return to_objects(compose("config", overrides=overrides))


__all__ = ["CONF_DIR", "ConfigError", "RUN_KEYS", "compose_objects", "effective_config", "irrelevant_keys",
           "register_schemas", "to_objects"]
