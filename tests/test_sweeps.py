"""Pre-flight sweep expansion (dcomm.sweeps): preset and command-line sweep values, checked in-process."""

from __future__ import annotations

import pytest
from hydra import compose, initialize_config_dir

from dcomm.cli import CONF_DIR, UserError, preflight
from dcomm.config import register_schemas, to_objects
from dcomm.sweeps import SweepError, dimensions, job_values, one_at_a_time, parse, sweep_configs


def _one(line: str):
    return parse([line])[0]


@pytest.mark.parametrize(
    "line, sweeper, values",
    [
        ("seed=3", "basic", ["seed=3"]),
        ("arm=m16,m8", "basic", ["arm=m16", "arm=m8"]),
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
        ("arm=glob(m1*)", "optuna",
         "arm=glob(m1*): the Optuna sweeper takes lists, choice(), range() and interval(), not glob()"),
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
    preset = parse(["arm=m16,m8", "seed=range(2)"])
    dims = dimensions(preset, parse(["arm=m4", "train.epochs=5"]), "basic")
    assert dims == [["arm=m4"], ["seed=0", "seed=1"], ["train.epochs=5"]]


def test_one_at_a_time_composes_the_sum_not_the_product():
    dims = [["a=1", "a=2", "a=3"], ["b=x", "b=y"]]
    assert one_at_a_time(dims, ["hydra.sweep.dir=d"]) == [
        ["hydra.sweep.dir=d", "a=1", "b=x"],
        ["hydra.sweep.dir=d", "a=2", "b=x"],
        ["hydra.sweep.dir=d", "a=3", "b=x"],
        ["hydra.sweep.dir=d", "a=1", "b=y"],
    ]


def _configs(*overrides: str, multirun: bool = False):
    register_schemas()
    with initialize_config_dir(str(CONF_DIR), version_base="1.3"):
        return sweep_configs(list(overrides), lambda o: compose("config", overrides=o, return_hydra_config=True),
                             multirun)


def test_preset_params_are_expanded():
    configs = _configs("experiment=cora_levels")
    got = [(c.hydra.runtime.choices.arm, c.seed) for c in configs]
    assert got == [("real8", 0), ("m16", 0), ("m8", 0), ("m4", 0), ("m2", 0), ("m2_wide", 0),
                   ("real8", 1), ("real8", 2), ("real8", 3), ("real8", 4)]


@pytest.mark.parametrize("group", ["arm", "grid_arm"])
def test_every_named_arm_composes_and_validates(group):
    task = ["task=gridnav"] if group == "grid_arm" else []
    names = sorted(p.stem for p in (CONF_DIR / group).glob("*.yaml"))
    assert len(names) >= 10
    for name in names:
        (cfg,) = _configs(*task, f"{group}={name}")
        objs = to_objects(cfg)
        assert objs["task"].name == ("gridnav" if task else "cora"), name
    wide = to_objects(_configs("arm=m2_wide")[0])["model"]
    assert (wide.heads, wide.hidden, wide.out_heads) == (16, 8, 8)


def test_command_line_fixes_a_preset_dimension():
    configs = _configs("experiment=cora_levels", "arm=m8")
    assert [(c.hydra.runtime.choices.arm, c.seed) for c in configs] == [("m8", s) for s in range(5)]


def test_optuna_preset_checks_choices_and_interval_ends():
    configs = _configs("experiment=cora_optuna")
    got = [(c.loss.lam, c.channel.levels) for c in configs]
    assert got == [(1e-4, 2), (3.0, 2), (1e-4, 4), (1e-4, 8), (1e-4, 16)]
    assert all(not c.model.norm and c.model.receiver_offset == 0 and c.loss.delay == 100 for c in configs)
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
        ("      arm: m16,m8x\n", "arm=m8x: no such option -- allowed arm: "),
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
        (["experiment=cora_levels", 'hydra.sweeper.params.arm="m16,nope"'], "arm=nope: no such option"),
        (["-m", "hydra.sweeper.params.seed=range(3)"],
         "hydra.sweeper.params.seed=range(3): Hydra's own settings cannot be swept; to hand a sweep to the "
         "sweeper, quote it: 'hydra.sweeper.params.seed=\"range(3)\"'"),
        (["experiment=cora_optuna", "loss.lam=interval(-1,3)"], "loss.lam must be a float >= 0, got -1.0"),
        (["experiment=cora_optuna", "channel.levels=interval(2,16)"],
         "channel.levels: Value '2.0' of type 'float' could not be converted to Integer"),
        (["experiment=cora_optuna", "objectives=[val_acc]"],
         "objectives has 1 metric(s) (val_acc) but hydra.sweeper.direction has 2 (maximize, minimize)"),
        (["experiment=cora_optuna", "hydra.sweeper.direction=[maximize,up]"],
         "hydra.sweeper.direction: 'up' is not one of minimize, maximize"),
        (["-m", "launcher=joblib", "hydra.launcher.n_jobs=two"],
         "hydra.launcher.n_jobs: Value 'two' of type 'str' could not be converted to Integer"),
    ],
    ids=["params-override", "unquoted-hydra-sweep", "interval-end", "float-interval-on-int", "objectives",
         "direction", "launcher-setting"],
)
def test_sweep_mistakes_fail_the_preflight(tmp_path, argv, message):
    with pytest.raises(UserError) as err:
        preflight([*argv, f"data.root={tmp_path / 'data'}"])
    assert str(err.value).startswith(message), str(err.value)
    assert not (tmp_path / "data").exists()
