"""Sweep expansion (dcomm.sweeps): the dcomm sweeper's job list, and the pre-flight's preset and
command-line sweep values, checked in-process."""

from __future__ import annotations

import functools
import itertools

import pytest
from omegaconf import OmegaConf
from hydra import compose, initialize_config_dir
from hydra._internal.core_plugins.basic_sweeper import BasicSweeper

from dcomm.cli import CONF_DIR, UserError, preflight
from dcomm.config import register_schemas, to_objects
from dcomm.sweeps import (SweepError, dimensions, job_list, job_values, one_at_a_time, parse, split_line,
                          sweep_configs)


def _one(line: str):
    return parse([line])[0]


@pytest.mark.parametrize(
    "line, sweeper, values",
    [
        ("seed=3", "basic", ["seed=3"]),
        ("channel=real,discrete", "basic", ["channel=real", "channel=discrete"]),
        ("channel.levels=16,8", "dcomm", ["channel.levels=16", "channel.levels=8"]),
        ("seed=range(3)", "basic", ["seed=0", "seed=1", "seed=2"]),
        ("channel.levels=choice(2,4)", "optuna", ["channel.levels=2", "channel.levels=4"]),
        # Optuna's int distribution for an unshuffled range includes the end; the basic sweeper's does not
        ("seed=range(1,4)", "optuna", ["seed=1", "seed=2", "seed=3", "seed=4"]),
        ("seed=range(0,5,2)", "optuna", ["seed=0", "seed=2", "seed=4"]),
        # an interval is checked at its two ends (Hydra's grammar makes them floats)
        ("loss.lam=tag(log, interval(1e-4, 3))", "optuna", ["loss.lam=0.0001", "loss.lam=3.0"]),
        ("+x=1,2", "basic", ["+x=1", "+x=2"]),
    ],
)
def test_job_values(line, sweeper, values):
    assert job_values(_one(line), sweeper) == values


@pytest.mark.parametrize(
    "line, sweeper, message",
    [
        ("loss.lam=interval(0,1)", "basic",
         "loss.lam=interval(0,1): the basic sweeper takes lists, choice() and range(); interval() needs an "
         "optimizing sweeper (e.g. experiment=cora_optuna)"),
        ("loss.lam=interval(0,1)", "dcomm",
         "loss.lam=interval(0,1): the dcomm sweeper takes lists, choice() and range(); interval() needs an "
         "optimizing sweeper (e.g. experiment=cora_optuna)"),
        ("channel=glob(d*)", "optuna",
         "channel=glob(d*): the Optuna sweeper takes lists, choice(), range() and interval(), not glob()"),
        ("seed=range(0,5,0)", "basic", "seed=range(0,5,0): range() arg 3 must not be zero"),
    ],
)
def test_unsupported_sweeps_are_one_line(line, sweeper, message):
    with pytest.raises(SweepError) as err:
        job_values(_one(line), sweeper)
    assert str(err.value) == message


def test_bad_override_names_the_params_key():
    with pytest.raises(SweepError) as err:
        parse(["seed=range(1,3"], " in hydra.sweeper.params.seed")
    assert str(err.value).startswith("bad override in hydra.sweeper.params.seed: ")


def test_a_later_override_of_a_key_replaces_the_preset_dimension():
    preset = parse(["channel.levels=16,8", "seed=range(2)"])
    dims = dimensions(preset, parse(["channel.levels=4", "train.epochs=5"]), "basic")
    assert dims == [["channel.levels=4"], ["seed=0", "seed=1"], ["train.epochs=5"]]


def test_one_at_a_time_composes_the_sum_not_the_product():
    dims = [["a=1", "a=2", "a=3"], ["b=x", "b=y"]]
    assert one_at_a_time(dims, ["hydra.sweep.dir=d"]) == [
        ["hydra.sweep.dir=d", "a=1", "b=x"],
        ["hydra.sweep.dir=d", "a=2", "b=x"],
        ["hydra.sweep.dir=d", "a=3", "b=x"],
        ["hydra.sweep.dir=d", "a=1", "b=y"],
    ]


@functools.cache
def _compose(overrides: tuple[str, ...]):
    """The config (Hydra's own node included, as the pre-flight and a job compose it) of ``overrides``.
    Composing is most of this module's time and the tests only read what it returns: cached, so that the
    pre-flight's expansion and the sweeper's job list of a preset share the configs they both compose."""
    register_schemas()
    with initialize_config_dir(str(CONF_DIR), version_base="1.3"):
        return compose("config", overrides=list(overrides), return_hydra_config=True)


def _configs(*overrides: str, multirun: bool = False):
    return sweep_configs(list(overrides), lambda o: _compose(tuple(o)), multirun)


def _levels(c):
    return c.channel.get("levels")


def test_preset_arms_and_params_are_expanded_per_arm_line():
    """cora_levels: each arm line's base (its first values, seed 0), each of its other values, each other
    seed; the arm lines in order."""
    configs = _configs("experiment=cora_levels")
    got = [(c.hydra.runtime.choices.arm, c.channel.name, _levels(c), c.model.heads, c.seed) for c in configs]
    real = [(None, "real", None, 8, s) for s in range(5)]
    discrete = [(None, "discrete", m, 8, 0) for m in (16, 8, 4, 2)] + [(None, "discrete", 16, 8, s) for s in range(1, 5)]
    wide = [("m2_wide", "discrete", 2, 16, s) for s in range(5)]
    assert got == real + discrete + wide


def test_every_named_arm_composes_and_validates():
    names = sorted(p.stem for p in (CONF_DIR / "arm").glob("*.yaml"))
    assert names == ["grid_wire", "m2_wide", "rcl_fair", "wire_best", "wire_distill"]
    for name in names:
        (cfg,) = _configs(*(["task=gridnav"] if name == "rcl_fair" else []), f"arm={name}")
        assert to_objects(cfg)["task"].name == ("gridnav" if name in ("grid_wire", "rcl_fair") else "cora"), name
    wide = to_objects(_configs("arm=m2_wide")[0])
    assert (wide["model"].heads, wide["model"].hidden, wide["model"].out_heads) == (16, 8, 8)
    assert (wide["channel"].name, wide["channel"].levels, wide["loss"].lam) == ("discrete", 2, 0.0)
    best = to_objects(_configs("arm=wire_best")[0])
    assert (best["channel"].levels, best["model"].hidden, best["model"].receiver_offset, best["model"].prior,
            best["model"].rate_prior) == (4, 4, 0.5, "side", "dithered")
    assert (best["loss"].lam, best["loss"].rate, best["loss"].delay, best["loss"].ramp) == (0.0, 0.15, 100, 100)
    # the grid arm is the explicit command it names, nothing more
    explicit = "task=gridnav channel=discrete channel.levels=16 channel.dither=none model.message_from=goal"
    grid, plain = _configs("arm=grid_wire")[0], _configs(*explicit.split())[0]
    grid, plain = ({k: v for k, v in OmegaConf.to_container(c).items() if k != "hydra"} for c in (grid, plain))
    assert grid == plain



def test_command_line_fixes_a_preset_dimension():
    configs = _configs("experiment=cora_levels", "seed=3")
    assert [(c.channel.name, _levels(c), c.seed) for c in configs] == [
        ("real", None, 3), ("discrete", 16, 3), ("discrete", 8, 3), ("discrete", 4, 3), ("discrete", 2, 3),
        ("discrete", 2, 3)]
    assert configs[-1].model.heads == 16


@pytest.mark.slow  # ~40 configs composed; make test checks the per-value pre-flight on cora_levels
# (test_preset_arms_and_params_are_expanded_per_arm_line) and cora_penalty's arms in test_cora_penalty_jobs
def test_penalty_preset_checks_every_value_of_every_arm_line():
    configs = _configs("experiment=cora_penalty")
    seen = {(c.channel.name, _levels(c), c.model.hidden, c.loss.lam, c.loss.delay, c.loss.ramp) for c in configs}
    lams = (1e-6, 1e-5, 1e-4, 1e-3, 5e-3, 1e-2, 5e-2, 1e-1, 0.3, 1.0, 3.0)
    assert {("discrete", m, 8, 0.0, 0, 0) for m in (16, 8)} <= seen
    assert {("discrete", 16, 8, lam, 100, 100) for lam in lams} <= seen  # the lambda values at M's first value
    assert ("discrete", 8, 8, 1e-6, 100, 100) in seen  # M's other value at lambda's first
    assert {("real", None, h, 0.0, 0, 0) for h in (8, 1)} <= seen
    assert {("discrete", 16, h, 0.0, 0, 0) for h in (4, 2)} <= seen
    assert {("discrete", 16, 4, lam, 100, 100) for lam in (0.1, 0.3, 1.0)} <= seen
    assert {c.seed for c in configs} == set(range(5))
    assert len(configs) == len({tuple(c.hydra.overrides.task) for c in configs})  # none composed twice


def test_optuna_preset_checks_choices_and_interval_ends():
    configs = _configs("experiment=cora_optuna")
    got = [(c.loss.lam, c.channel.levels) for c in configs]
    assert got == [(1e-4, 2), (3.0, 2), (1e-4, 4), (1e-4, 8), (1e-4, 16)]
    assert all(c.model.receiver_offset == 0 and c.model.hidden == 8 and c.loss.delay == 100 for c in configs)
    assert list(configs[0].objectives) == ["val_acc", "expected_bits_per_edge"]


def test_single_run_composes_once_and_rejects_a_sweep():
    configs = _configs("channel.levels=4")
    assert [c.channel.levels for c in configs] == [4]
    with pytest.raises(SweepError) as err:
        _configs("channel.levels=4,8")
    assert str(err.value) == "channel.levels=4,8: a sweep needs -m (--multirun); for a list write key=[a,b]"


# -- through the pre-flight: a typo anywhere in a sweep is one UserError, before data is copied ---------------
@pytest.fixture
def typo_preset(tmp_path):
    """A preset in an extra config dir (hydra.searchpath), like conf/experiment/ but with typos."""
    (tmp_path / "conf" / "experiment").mkdir(parents=True)

    def write(params: str) -> list[str]:
        (tmp_path / "conf" / "experiment" / "typo.yaml").write_text(
            "# @package _global_\nhydra:\n  mode: MULTIRUN\n  sweeper:\n    params:\n" + params)
        return [f"hydra.searchpath=[file://{tmp_path / 'conf'}]", "experiment=typo", f"data.root={tmp_path / 'data'}"]

    return write


@pytest.mark.parametrize(
    "params, message",
    [
        ("      arm: m2_wide,m2x\n", "arm=m2x: no such option -- allowed arm: grid_wire, m2_wide, rcl_fair, wire_best"),
        ("      channel.levels: 4,1\n", "channel.levels must be an integer >= 2, got 1"),
        ("      seed: range(1,3\n", "bad override in hydra.sweeper.params.seed: "),
        ("      loss.lam: interval(0,1)\n", "loss.lam=interval(0,1): the basic sweeper takes lists"),
    ],
    ids=["group-option", "bad-value", "syntax", "interval-in-basic"],
)
def test_typo_in_a_preset_fails_the_preflight(tmp_path, typo_preset, params, message):
    with pytest.raises(UserError) as err:
        preflight(typo_preset(params))
    assert str(err.value).startswith(message), str(err.value)
    assert not (tmp_path / "data").exists()


@pytest.mark.parametrize(
    "argv, message",
    [
        (["experiment=cora_levels", 'hydra.sweeper.arms=["channel.levels=16"]', '+hydra.sweeper.params.arm="m2_wide,nope"'],
         "arm=nope: no such option"),
        (["-m", "hydra.sweeper.params.seed=range(3)"],
         "hydra.sweeper.params.seed=range(3): Hydra's own settings cannot be swept; to hand a sweep to the "
         "sweeper, quote it: 'hydra.sweeper.params.seed=\"range(3)\"'"),
        (["experiment=cora_optuna", "loss.lam=interval(-1,3)"], "loss.lam must be a finite float >= 0, got -1.0"),
        (["experiment=cora_optuna", "channel.levels=interval(2,16)"],
         "channel.levels: Value '2.0' of type 'float' could not be converted to Integer"),
        (["experiment=cora_optuna", "objectives=[val_acc]"],
         "objectives has 1 metric(s) (val_acc) but hydra.sweeper.direction has 2 (maximize, minimize)"),
        (["experiment=cora_optuna", "hydra.sweeper.direction=[maximize,up]"],
         "hydra.sweeper.direction: 'up' is not one of minimize, maximize"),
        (["-m", "launcher=joblib", "hydra.launcher.n_jobs=two"],
         "hydra.launcher.n_jobs: Value 'two' of type 'str' could not be converted to Integer"),
        (["-m", "launcher=joblib", "hydra.launcher.n_jobs=0", "seed=0,1"],
         "hydra.launcher.n_jobs must be a non-zero integer (jobs at once; -1: one per CPU core), got 0"),
        (["experiment=cora_optuna", "hydra.sweeper.n_jobs=0"],
         "hydra.sweeper.n_jobs must be an integer >= 1 (trials asked for at once), got 0"),
    ],
    ids=["params-override", "unquoted-hydra-sweep", "interval-end", "float-interval-on-int", "objectives",
         "direction", "launcher-setting", "joblib-no-jobs", "optuna-no-trials"],
)
def test_sweep_mistakes_fail_the_preflight(tmp_path, argv, message):
    with pytest.raises(UserError) as err:
        preflight([*argv, f"data.root={tmp_path / 'data'}"])
    assert str(err.value).startswith(message), str(err.value)
    assert not (tmp_path / "data").exists()


# -- the dcomm sweeper's job list (dcomm.sweeps.job_list) ---------------------------------------------------
@pytest.mark.parametrize(
    "line, items",
    [
        ("channel=discrete channel.levels=16,8", ["channel=discrete", "channel.levels=16,8"]),
        ("  a=1\tb=2  ", ["a=1", "b=2"]),
        ("model.x=[1, 2] loss.lam=0, 1", ["model.x=[1, 2]", "loss.lam=0,1"]),
        ("x='a b' y=\"c d\" z=choice(1, 2)", ["x='a b'", 'y="c d"', "z=choice(1, 2)"]),
        (r"x='it\'s a' y=2", [r"x='it\'s a'", "y=2"]),
        ("", []),
    ],
)
def test_split_line(line, items):
    assert split_line(line) == items


@pytest.mark.parametrize(
    "params, overrides",
    [
        ({"seed": "range(3)", "channel.levels": "16,8"}, []),
        ({"seed": "range(3)"}, ["seed=7,8", "train.epochs=5"]),
        ({"seed": "range(2)", "loss.lam": "0,1"}, ["loss.lam=3", "channel=real,discrete"]),
        (None, ["channel.levels=4,2", "seed=0"]),
        ({}, []),
    ],
)
def test_without_arms_the_job_list_is_the_basic_sweepers(params, overrides):
    lines = [f"{k}={v}" for k, v in (params or {}).items()] + overrides
    basic = [list(j) for j in BasicSweeper.split_arguments(parse(lines), None)[0]]
    assert job_list(params, None, overrides) == basic
    assert job_list(params, [], overrides) == basic


def test_arm_lines_are_products_concatenated_then_crossed_with_params():
    arms = ["channel.levels=16,8 loss.lam=0,1e-6,3 loss.delay=100 loss.ramp=100", "channel=real"]
    jobs = job_list({"seed": "range(2)"}, arms, [])
    penalty = [["channel.levels=" + m, "loss.lam=" + lam, "loss.delay=100", "loss.ramp=100", "seed=" + s]
               for m, lam, s in itertools.product(("16", "8"), ("0", "1e-06", "3"), ("0", "1"))]
    assert jobs == penalty + [["channel=real", "seed=0"], ["channel=real", "seed=1"]]
    assert len(jobs) == 2 * 3 * 2 + 2


def test_command_line_replaces_a_dimension_or_applies_to_every_job():
    arms = ["channel=discrete channel.levels=16,8 loss.lam=0,1", "channel=real"]
    params = {"seed": "range(5)"}
    # a swept key of the params: the command line's values instead
    assert [j[-2:] for j in job_list(params, arms, ["seed=7,8", "train.epochs=5"])][:2] == [
        ["seed=7", "train.epochs=5"], ["seed=8", "train.epochs=5"]]
    assert len(job_list(params, arms, ["seed=7,8"])) == (2 * 2 + 1) * 2
    # a key an arm line sweeps: replaced in that arm, added to the others; repeats are dropped
    jobs = job_list(params, arms, ["loss.lam=3", "seed=0"])
    assert jobs == [["channel=discrete", "channel.levels=16", "loss.lam=3", "seed=0"],
                    ["channel=discrete", "channel.levels=8", "loss.lam=3", "seed=0"],
                    ["channel=real", "seed=0", "loss.lam=3"]]
    # a new sweep: crossed with everything (last key fastest)
    jobs = job_list(params, ["channel=real"], ["seed=0", "train.lr=0.01,0.1"])
    assert jobs == [["channel=real", "seed=0", "train.lr=0.01"], ["channel=real", "seed=0", "train.lr=0.1"]]


def test_an_arm_repeating_an_earlier_one_is_dropped_in_order():
    jobs = job_list(None, ["channel.levels=16,8", "channel.levels=4,16", "channel.levels=8 channel=discrete"], [])
    assert jobs == [["channel.levels=16"], ["channel.levels=8"], ["channel.levels=4"],
                    ["channel.levels=8", "channel=discrete"]]


@pytest.mark.parametrize(
    "arms, params, overrides, message",
    [
        (["channel=real", "channel.levels=16,"], None, [], "bad override in hydra.sweeper.arms[1]: "),
        (["loss.lam=interval(0,1)"], None, [], "loss.lam=interval(0,1): the dcomm sweeper takes lists"),
        (["channel=real"], {"seed": "range(1,3"}, [], "bad override in hydra.sweeper.params.seed: "),
        (["seed=range(0,5,0)"], None, [], "seed=range(0,5,0): range() arg 3 must not be zero"),
    ],
)
def test_job_list_errors_are_one_line(arms, params, overrides, message):
    with pytest.raises(SweepError) as err:
        job_list(params, arms, overrides)
    assert str(err.value).startswith(message), str(err.value)
    assert "\n" not in str(err.value)


@functools.cache
def _preset_jobs(name: str, *overrides: str, compose_arms: bool = True):
    """The preset's job list and the effective config of each arm at its first seed (composing is most of
    a call: read-only results, cached; ``compose_arms=False``: the job list alone)."""
    cfg = _compose((f"experiment={name}", *overrides))
    sw = cfg.hydra.sweeper
    assert sw._target_ == "hydra_plugins.dcomm_sweeper.dcomm_sweeper.DcommSweeper"
    assert sw.max_batch_size is None
    assert cfg.hydra.sweep.dir == f"outputs/sweeps/{name}"
    task = [f"experiment={name}", *overrides]
    jobs = job_list(sw.params, sw.arms, task)
    # the effective config of every arm (at its first seed): what the job would run
    arms = {}
    for job in jobs if compose_arms else []:
        key = tuple(o for o in job if not o.startswith("seed="))
        if key not in arms:
            arms[key] = to_objects(_compose(tuple(job)))
    return jobs, arms


def _seeds(jobs):
    out: dict[tuple, list[int]] = {}
    for job in jobs:
        out.setdefault(tuple(o for o in job if not o.startswith("seed=")), []).extend(
            int(o.split("=")[1]) for o in job if o.startswith("seed="))
    return out


def _cora(objs):
    c, m, loss = objs["channel"], objs["model"], objs["loss"]
    return (c.name, getattr(c, "levels", None), m.hidden, m.heads, m.out_heads, loss.lam, loss.delay, loss.ramp)


def _grid(objs):
    c = objs["channel"]
    return (objs["task"].name, c.name, getattr(c, "levels", None), getattr(c, "bits", None),
            objs["model"].message_size, objs["loss"].lam)


def test_cora_levels_jobs():
    jobs, arms = _preset_jobs("cora_levels")
    assert len(jobs) == 6 * 5
    assert all(s == list(range(5)) for s in _seeds(jobs).values())
    assert [_cora(o) for o in arms.values()] == [
        ("real", None, 8, 8, 1, 0.0, 0, 0),
        *[("discrete", m, 8, 8, 1, 0.0, 0, 0) for m in (16, 8, 4, 2)],
        ("discrete", 2, 8, 16, 8, 0.0, 0, 0)]


def test_cora_penalty_jobs():
    jobs, arms = _preset_jobs("cora_penalty")
    assert len(jobs) == (2 * 12 + 2 + 2 + 3) * 5 == 155
    assert all(s == list(range(5)) for s in _seeds(jobs).values())
    lams = (1e-6, 1e-5, 1e-4, 1e-3, 5e-3, 1e-2, 5e-2, 1e-1, 0.3, 1.0, 3.0)
    expected = [("discrete", m, 8, 8, 1, 0.0, 0, 0) for m in (16, 8)]  # lambda 0: no schedule
    expected += [("discrete", m, 8, 8, 1, lam, 100, 100) for m in (16, 8) for lam in lams]
    expected += [("real", None, h, 8, 1, 0.0, 0, 0) for h in (8, 1)]
    expected += [("discrete", 16, h, 8, 1, 0.0, 0, 0) for h in (4, 2)]
    expected += [("discrete", 16, 4, 8, 1, lam, 100, 100) for lam in (0.1, 0.3, 1.0)]
    assert [_cora(o) for o in arms.values()] == expected


def test_cora_wire_jobs():
    jobs, arms = _preset_jobs("cora_wire")
    assert len(jobs) == 4 * 20
    assert all(s == list(range(20)) for s in _seeds(jobs).values())
    assert [_cora(o) for o in arms.values()] == [("real", None, 8, 8, 1, 0.0, 0, 0)] + [
        ("discrete", 4, 4, 8, 1, 0.0, 100, 100)] * 3
    assert [(o["model"].prior, o["loss"].rate, o["model"].receiver_offset) for o in list(arms.values())[1:]] == [
        ("side", 0.35, 0.5), ("side", 0.15, 0.5), ("side", 0.25, 0.5)]
    teachers = [o.get("teacher") for o in arms.values()]
    assert teachers[0] is None and teachers[2] is None
    assert all((t.weight, t.temperature, t.overrides) == (1.0, 4.0, ["channel=real"]) for t in teachers[1::2][:1] + teachers[3:])


def test_grid_channels_jobs():
    jobs, arms = _preset_jobs("grid_channels")
    assert len(jobs) == 5 * 3
    assert all(s == list(range(3)) for s in _seeds(jobs).values())
    assert [_grid(o) for o in arms.values()] == [
        ("gridnav", "real", None, None, 10, 0.0), ("gridnav", "discrete", 16, None, 10, 0.0),
        ("gridnav", "bernoulli", None, 40, 10, 0.0), ("gridnav", "gumbel", 16, None, 10, 0.0),
        ("gridnav", "none", None, None, 10, 0.0)]


def test_grid_wire_jobs():
    jobs, arms = _preset_jobs("grid_wire")
    assert len(jobs) == 5 and all(s == list(range(5)) for s in _seeds(jobs).values())
    (o,) = arms.values()
    assert (o["task"].name, o["channel"].levels, o["channel"].dither, o["model"].message_from) == (
        "gridnav", 16, "none", "goal")


@pytest.mark.slow  # 12 arms composed; make test checks a channels preset's jobs on the grid (test_grid_channels_jobs)
def test_vmas_channels_jobs():
    jobs, arms = _preset_jobs("vmas_channels")
    assert len(jobs) == 6 * 2 * 3
    assert all(s == list(range(3)) for s in _seeds(jobs).values())
    got = [(o["task"].name, o["env"].scenario, o["channel"].name, getattr(o["channel"], "levels", None),
            getattr(o["channel"], "bits", None), o["model"].receiver_gain, o["train"].msg_entropy_coeff, o["env"].comm)
           for o in arms.values()]
    assert got == [("vmas", s, *arm) for arm in [
        ("real", None, None, 4.0, 0.0, 0), ("discrete", 16, None, 4.0, 0.0, 0), ("bernoulli", None, 40, 2.0, 0.0, 0),
        ("gumbel", 16, None, 4.0, 0.0, 0), ("none", None, None, 4.0, 0.0, 0), ("none", None, None, 4.0, 0.0, 10)]
        for s in ("simple_reference", "simple_speaker_listener")]


def test_grid_capacity_jobs():
    jobs, arms = _preset_jobs("grid_capacity")
    assert len(jobs) == 7 * 3
    assert all(s == list(range(3)) for s in _seeds(jobs).values())
    assert [_grid(o) for o in arms.values()] == [
        ("gridnav", "real", None, None, 10, 0.0), *[("gridnav", "discrete", m, None, 10, 0.0) for m in (16, 8, 4, 2)],
        ("gridnav", "discrete", 2, None, 5, 0.0), ("gridnav", "discrete", 2, None, 2, 0.0)]


def test_job_order_is_deterministic_and_seed_varies_fastest():
    jobs, _ = _preset_jobs("grid_capacity")
    assert jobs[:4] == [["channel=real", "seed=0", "experiment=grid_capacity"],
                        ["channel=real", "seed=1", "experiment=grid_capacity"],
                        ["channel=real", "seed=2", "experiment=grid_capacity"],
                        ["channel=discrete", "channel.levels=16", "seed=0", "experiment=grid_capacity"]]
    assert jobs[-1] == ["channel=discrete", "channel.levels=2", "model.message_size=2", "seed=2",
                        "experiment=grid_capacity"]
    assert _preset_jobs("grid_capacity", compose_arms=False)[0] == jobs  # the job list made again, not the cached one


def test_the_quick_penalty_sweep_of_the_makefile():
    """make reproduce-quick cuts cora_penalty down by replacing its arms on the command line."""
    arms = 'hydra.sweeper.arms=["channel=discrete channel.levels=8 loss.lam=0,0.3,1","channel=real"]'
    jobs, objs = _preset_jobs("cora_penalty", arms, 'hydra.sweeper.params.seed="range(1)"', "loss.delay=20",
                              "loss.ramp=20")
    assert len(jobs) == 4
    assert [_cora(o) for o in objs.values()] == [
        ("discrete", 8, 8, 8, 1, lam, 20, 20) for lam in (0.0, 0.3, 1.0)] + [("real", None, 8, 8, 1, 0.0, 20, 20)]


# -- the pre-flight on arm lines: a mistake in any arm is one UserError, before data is copied ---------------
@pytest.mark.parametrize(
    "arms, message",
    [
        ('["channel=real","channel=discrete channel.levels=16,1"]', "channel.levels must be an integer >= 2, got 1"),
        ('["arm=m2_wide,m2_wid"]', "arm=m2_wid: no such option -- allowed arm: grid_wire, m2_wide, rcl_fair, wire_best"),
        ('["channel=discrte"]', "channel=discrte: no such option -- allowed channel: "),
        ('["channel=real","channel.levels=16,"]', "bad override in hydra.sweeper.arms[1]: "),
        ('["channel=discrete loss.lam=interval(0,1)"]', "loss.lam=interval(0,1): the dcomm sweeper takes lists"),
    ],
    ids=["bad-value-in-a-later-value", "group-option", "group-option-base", "syntax", "interval"],
)
def test_a_mistake_in_an_arm_line_fails_the_preflight(tmp_path, arms, message):
    with pytest.raises(UserError) as err:
        preflight(["experiment=cora_levels", f"hydra.sweeper.arms={arms}", f"data.root={tmp_path / 'data'}"])
    assert str(err.value).startswith(message), str(err.value)
    assert not (tmp_path / "data").exists()


def test_the_vmas_team_preset_sweeps_n_for_every_arm_and_each_job_validates():
    configs = _configs("experiment=vmas_team", 'hydra.sweeper.params.seed="range(1)"')
    got = {(c.channel.name, c.model.get("receiver"), c.env.kwargs.n_agents) for c in configs}
    assert {n for *_, n in got} == {2, 4, 8, 16} and {(ch, r) for ch, r, _ in got} == {
        ("real", "slots"), ("discrete", "slots"), ("none", "slots"), ("discrete", "attention")}
    assert all(c.env.scenario == "team_reference" for c in configs)
    for c in configs[:: len(configs) // 4]:
        to_objects(c)
