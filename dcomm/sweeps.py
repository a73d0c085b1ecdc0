"""Sweep expansion: the job list of the dcomm sweeper, and the pre-flight's configs to check.

Hydra's basic sweeper, the dcomm sweeper (``hydra/sweeper=dcomm``, hydra_plugins/dcomm_sweeper) and
the Optuna sweeper take their search space from ``hydra.sweeper.params`` (a preset's, or
``'hydra.sweeper.params.k="..."'`` on the command line) followed by the command line's own
overrides; a key given twice keeps the last. The dcomm sweeper adds ``hydra.sweeper.arms``: override
lines, each expanded as a product of its own sweeps and put before the params (see ``job_list``).

Pre-flight (``sweep_configs``): each key is one dimension with the values a job can get: every item
of a list, ``choice()`` or ``range()`` (Optuna includes the end of an unshuffled ``range()``), and
for Optuna the two ends of an ``interval()``. The first value of every dimension gives the base
config; each other value is composed once on top of it, so the number of configs is the sum of the
dimensions' sizes, not their product. With arms this is done once per arm line (its keys first).
The launcher's settings are checked too (:func:`dcomm.launchers.check_launcher`), and the Optuna
sweeper's objectives and batch size.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Mapping, Sequence
from typing import Any, Callable, Literal

from hydra.core.override_parser.types import IntervalSweep, Override, RangeSweep, ValueType
from omegaconf import DictConfig, ListConfig

Sweeper = Literal["basic", "dcomm", "optuna", "other"]
SWEEPERS: dict[str, Sweeper] = {
    "hydra._internal.core_plugins.basic_sweeper.BasicSweeper": "basic",
    "hydra_plugins.dcomm_sweeper.dcomm_sweeper.DcommSweeper": "dcomm",
    "hydra_plugins.hydra_optuna_sweeper.optuna_sweeper.OptunaSweeper": "optuna",
}
DIRECTIONS = ("minimize", "maximize")


class SweepError(ValueError):
    """A sweep that cannot run as written; the message is one line naming the override."""


def parse(lines: list[str], where: str = "") -> list[Override]:
    """Parse override strings with Hydra's grammar; ``where`` prefixes the error (e.g. the params key)."""
    from hydra.core.global_hydra import GlobalHydra
    from hydra.core.override_parser.overrides_parser import OverridesParser

    loader = GlobalHydra.instance().config_loader() if GlobalHydra.instance().is_initialized() else None
    parser = OverridesParser.create(config_loader=loader)  # the loader lets glob() list a group's options
    try:
        return parser.parse_overrides(lines)
    except Exception as exc:
        raise SweepError(f"bad override{where}: {str(exc).strip().splitlines()[0]}") from exc


def sweeper_of(cfg: DictConfig) -> Sweeper:
    """Which sweeper a composed config (with its ``hydra`` node) runs."""
    return SWEEPERS.get(str(cfg.hydra.sweeper.get("_target_")), "other")


def is_multirun(cfg: DictConfig) -> bool:
    """Whether the config itself asks for a multirun (``hydra.mode: MULTIRUN``, as the presets do)."""
    return str(getattr(cfg.hydra.get("mode"), "name", cfg.hydra.get("mode"))) == "MULTIRUN"


def _number(x: float) -> str:
    return str(int(x)) if isinstance(x, int) else repr(float(x))


def job_values(override: Override, sweeper: Sweeper) -> list[str]:
    """``key=value`` for each value a job can get from one override under ``sweeper``."""
    key = override.get_key_element()
    if not override.is_sweep_override():
        return [f"{key}={override.get_value_element_as_str()}"]
    value = override.value()
    if isinstance(value, IntervalSweep):
        if sweeper in ("basic", "dcomm"):
            raise SweepError(f"{override.input_line}: the {sweeper} sweeper takes lists, choice() and range(); "
                             f"interval() needs an optimizing sweeper (e.g. experiment=cora_optuna)")
        return [f"{key}={_number(value.start)}", f"{key}={_number(value.end)}"]
    if override.value_type == ValueType.GLOB_CHOICE_SWEEP and sweeper == "optuna":
        raise SweepError(f"{override.input_line}: the Optuna sweeper takes lists, choice(), range() and interval(), "
                         f"not glob()")
    try:
        values = [f"{key}={v}" for v in override.sweep_string_iterator()]
    except Exception as exc:
        raise SweepError(f"{override.input_line}: {str(exc).strip().splitlines()[0]}") from exc
    if sweeper == "optuna" and isinstance(value, RangeSweep) and not value.shuffle:
        start, stop, step = value.start, value.stop, value.step
        steps = (stop - start) / step if step else 0.5
        if abs(steps - round(steps)) < 1e-9:  # Optuna's int/discrete distribution includes its high end
            values.append(f"{key}={_number(stop)}")
    if not values:
        raise SweepError(f"{override.input_line}: the sweep has no values")
    return values


def dimensions(preset: list[Override], command_line: list[Override], sweeper: Sweeper) -> list[list[str]]:
    """One list of job overrides per key, preset params first, a later override of a key replacing it."""
    dims: OrderedDict[str, list[str]] = OrderedDict()
    for override in [*preset, *command_line]:
        dims[override.get_key_element()] = job_values(override, sweeper)
    return list(dims.values())


def one_at_a_time(dims: list[list[str]], fixed: list[str]) -> list[list[str]]:
    """The base (every dimension at its first value), then each other value with the rest at the base."""
    base = [d[0] for d in dims]
    out = [fixed + base]
    for i, dim in enumerate(dims):
        out += [fixed + base[:i] + [v] + base[i + 1:] for v in dim[1:]]
    return out


def split_line(line: str) -> list[str]:
    """The overrides of one arm line: split at whitespace outside quotes, brackets and parentheses.

    ``"channel=discrete channel.levels=16,8 model.tags=[a, b]"`` gives three overrides; a space
    after a comma continues the override (``loss.lam=0, 1`` is one sweep), as in Hydra's grammar.
    """
    out: list[str] = []
    cur: list[str] = []
    depth, quote, escaped = 0, "", False
    for ch in line:
        if quote:
            cur.append(ch)
            if escaped:
                escaped = False
            elif ch == "\\":
                escaped = True
            elif ch == quote:
                quote = ""
        elif ch in "'\"":
            quote = ch
            cur.append(ch)
        elif ch.isspace() and depth == 0:
            if cur and cur[-1] != ",":
                out.append("".join(cur))
                cur = []
        else:
            depth += (ch in "([{") - (ch in ")]}")
            cur.append(ch)
    if cur:
        out.append("".join(cur))
    return out


def _product(parsed: list[Override], sweeper: str = "dcomm") -> list[list[str]]:
    """BasicSweeper's product of ``parsed`` (a key given twice keeps its first place and last value)."""
    from hydra._internal.core_plugins.basic_sweeper import BasicSweeper

    for override in parsed:
        if not override.is_sweep_override():
            continue
        if not override.is_discrete_sweep():
            raise SweepError(f"{override.input_line}: the {sweeper} sweeper takes lists, choice() and range(); "
                             f"interval() needs an optimizing sweeper (e.g. experiment=cora_optuna)")
        try:
            list(override.sweep_string_iterator())
        except Exception as exc:  # e.g. a range() with a zero step
            raise SweepError(f"{override.input_line}: {str(exc).strip().splitlines()[0]}") from exc
    return [list(job) for job in BasicSweeper.split_arguments(parsed, None)[0]]


def job_list(params: Mapping[str, Any] | None, arms: Sequence[str] | None,
             overrides: Sequence[str]) -> list[list[str]]:
    """The jobs of a dcomm-sweeper sweep in job order: job ``i`` (``hydra.job.num``) gets ``[i]``.

    ``params`` is ``hydra.sweeper.params`` (key -> sweep string, crossed with everything), ``arms``
    is ``hydra.sweeper.arms`` (override lines) and ``overrides`` are the job overrides of the
    command line (``hydra.overrides.task`` of a multirun.yaml, without ``hydra.*`` keys).

    Without arms this is exactly BasicSweeper's list for ``params`` + ``overrides``. With arms, each
    arm line in turn is that list for ``arm line + params + overrides``: the product of the arm
    line's own sweeps and the params, later keys replacing earlier ones (so a command-line key,
    plain or swept, replaces that key in every arm and in the params; a new key applies to every
    job). A job that an earlier arm already gave (the same overrides in any order) is not
    repeated. The order is the arms in order, then the params (the last params key varies fastest).

    Each job is a list of ``key=value`` strings; raises ``SweepError`` with one line on a bad override.
    """
    tail = [o for k, v in (params or {}).items() for o in parse([f"{k}={v}"], f" in hydra.sweeper.params.{k}")]
    tail += parse(list(overrides))
    if not arms:
        return _product(tail, "basic")
    jobs: list[list[str]] = []
    seen: set[tuple[str, ...]] = set()
    for i, line in enumerate(arms):
        arm = parse(split_line(str(line)), f" in hydra.sweeper.arms[{i}]")
        for job in _product([*arm, *tail]):
            key = tuple(sorted(job))
            if key not in seen:
                seen.add(key)
                jobs.append(job)
    return jobs


def check_objectives(cfg: DictConfig) -> None:
    """An optimizing sweeper needs as many ``objectives`` (metric names) as it has directions."""
    direction = cfg.hydra.sweeper.get("direction")
    directions = list(direction) if isinstance(direction, (ListConfig, list, tuple)) else [direction]
    names = [str(getattr(d, "name", d)) for d in directions]  # a Direction enum or its name
    for name in names:
        if name not in DIRECTIONS:
            raise SweepError(f"hydra.sweeper.direction: {name!r} is not one of {', '.join(DIRECTIONS)}")
    objectives = cfg.get("objectives")
    if not objectives:
        raise SweepError(f"objectives: the Optuna sweeper needs {len(names)} metrics.json key(s) to optimize, "
                         f"one per hydra.sweeper.direction, e.g. objectives=[val_acc]")
    if len(objectives) != len(names):
        raise SweepError(f"objectives has {len(objectives)} metric(s) ({', '.join(map(str, objectives))}) but "
                         f"hydra.sweeper.direction has {len(names)} ({', '.join(names)})")


def check_optuna_batch(cfg: DictConfig) -> None:
    """The Optuna sweeper asks ``hydra.sweeper.n_jobs`` trials at a time: fewer than one never ends."""
    n_jobs = cfg.hydra.sweeper.get("n_jobs")
    if isinstance(n_jobs, bool) or not isinstance(n_jobs, int) or n_jobs < 1:
        raise SweepError(f"hydra.sweeper.n_jobs must be an integer >= 1 (trials asked for at once), got {n_jobs!r}")


def sweep_configs(overrides: list[str], compose: Callable[[list[str]], DictConfig], multirun: bool,
                  check: Callable[[DictConfig], Any] | None = None) -> list[DictConfig]:
    """Every config the pre-flight must check for this command line (``compose`` includes ``hydra``).

    ``multirun`` is the command line's ``-m``; a config with ``hydra.mode: MULTIRUN`` is a multirun too.
    Without a multirun a sweep override is an error, as in Hydra. ``check`` is called on each config
    as soon as it is composed (a mistake in one value stops before the rest are composed).
    """
    check = check or (lambda cfg: None)
    parsed = parse(overrides)
    sweeps = [o for o in parsed if o.is_sweep_override()]
    probe = compose([o.input_line for o in parsed if not o.is_sweep_override()])
    if not (multirun or is_multirun(probe)):
        if sweeps:
            raise SweepError(f"{sweeps[0].input_line}: a sweep needs -m (--multirun); for a list write key=[a,b]")
        check(probe)
        return [probe]
    hydra_sweeps = [o for o in sweeps if o.is_hydra_override()]
    if hydra_sweeps:
        line = hydra_sweeps[0].input_line
        raise SweepError(f"{line}: Hydra's own settings cannot be swept; to hand a sweep to the sweeper, quote "
                         f"it: '{line.split('=', 1)[0]}=\"{line.split('=', 1)[1]}\"'")
    sweeper = sweeper_of(probe)
    params: dict[str, Any] = dict(probe.hydra.sweeper.get("params") or {}) if sweeper != "other" else {}
    preset = [o for k, v in params.items() for o in parse([f"{k}={v}"], f" in hydra.sweeper.params.{k}")]
    arm_lines = list(probe.hydra.sweeper.get("arms") or []) if sweeper == "dcomm" else []
    arms = [parse(split_line(str(line)), f" in hydra.sweeper.arms[{i}]") for i, line in enumerate(arm_lines)]
    fixed = [o.input_line for o in parsed if o.is_hydra_override()]
    command_line = [o for o in parsed if not o.is_hydra_override()]
    todo: dict[tuple[str, ...], list[str]] = {}  # in order, each set of overrides composed once
    for arm in arms or [[]]:
        for lines in one_at_a_time(dimensions([*arm, *preset], command_line, sweeper), fixed):
            todo.setdefault(tuple(lines), lines)
    if sweeper == "dcomm":  # the sweeper's own expansion must succeed too (what the launcher gets)
        job_list(params, arm_lines, [o.input_line for o in command_line])
    from dcomm.launchers import LauncherError, check_launcher

    configs = []
    for lines in todo.values():
        cfg = compose(lines)
        try:
            check_launcher(cfg)
        except LauncherError as exc:
            raise SweepError(str(exc)) from exc
        check(cfg)
        configs.append(cfg)
    if sweeper == "optuna":
        check_objectives(configs[0])
        check_optuna_batch(configs[0])
    return configs
