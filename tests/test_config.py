"""Composed configs (``dcomm.config``): every group becomes its validated dataclass, top-level keys are
checked, a bad value is one line from the CLI, and ``effective_config`` keeps only what results depend on."""

from __future__ import annotations

import dataclasses

import pytest
from hydra.core.config_store import ConfigStore

from dcomm.config import RUN_KEYS, ConfigError, _package, effective_config, register_schemas, to_objects
from dcomm.registry import REGISTRIES


# -- top-level keys ---------------------------------------------------------------------------------
@pytest.mark.parametrize("value, shown", [("abc", "'abc'"), ("1.5", "1.5"), ("true", "True"), ("null", "None")])
def test_a_non_integer_seed_is_one_line_from_the_cli(tmp_path, dcomm_main, assert_one_line_error,
                                                    assert_nothing_written, value, shown):
    proc = dcomm_main(f"seed={value}")
    assert proc.returncode == 2
    line = assert_one_line_error(proc)
    assert line == f"dcomm: error: seed must be an integer, got {shown}"
    assert_nothing_written(tmp_path)


@pytest.mark.parametrize("override, message", [
    ("seed=abc", "seed must be an integer, got 'abc'"),
    ("resume=maybe", "resume must be true, false or null; got 'maybe'"),
    ("progress=1", "progress must be true, false or null; got 1"),
    ("objectives=val_acc", "objectives must be null or a list of metric names, got 'val_acc'"),
    ("objectives=[val_acc,3]", "objectives must be null or a list of metric names, got ['val_acc', 3]"),
])
def test_top_level_keys_are_checked(compose_cfg, override, message):
    with pytest.raises(ConfigError) as exc:
        to_objects(compose_cfg(override))
    assert str(exc.value) == message


def test_valid_top_level_values(compose_cfg):
    for override in ("seed=7", "resume=true", "resume=null", "progress=false", "objectives=[val_acc,test_acc]"):
        to_objects(compose_cfg(override))


# -- groups become their dataclasses ------------------------------------------------------------------
def test_every_group_becomes_its_registered_dataclass(compose_cfg):
    for overrides in ((), ("task=gridnav",), ("channel=gumbel", "logger=csv")):
        cfg = compose_cfg(*overrides)
        objs = to_objects(cfg)
        for group, obj in objs.items():
            if group == "data":  # a plain section of conf/config.yaml, no schema
                assert obj.root == cfg.data.root
                continue
            entry = REGISTRIES[group][obj.name]
            assert type(obj) is entry.config, group
    objs = to_objects(compose_cfg("task=gridnav", "channel=bernoulli", "channel.bits=12"))
    assert {g: o.name for g, o in objs.items() if g != "data"} == {
        "channel": "bernoulli", "loss": "length", "model": "ffcomm", "train": "a2c", "env": "gridnav",
        "task": "gridnav", "logger": "wandb", "faults": "none"}
    assert objs["channel"].bits == 12


@pytest.mark.parametrize("override, message", [
    ("channel.levels=1", "channel.levels must be an integer >= 2, got 1"),
    ("task.dataset=Nope", "task.dataset must be one of Cora, CiteSeer, PubMed, synthetic; got 'Nope'"),
    ("train.epochs=0", "train.epochs must be an integer >= 1, got 0"),
    ("model.dropout=1.0", "model.dropout must lie in [0, 1), got 1.0"),
    ("logger.mode=cloud", "logger.mode must be one of offline, online, disabled; got 'cloud'"),
])
def test_a_bad_group_value_is_a_config_error_naming_the_key(compose_cfg, override, message):
    with pytest.raises(ConfigError) as exc:
        to_objects(compose_cfg(override))
    assert str(exc.value) == message


def test_a_missing_value_is_a_config_error_naming_the_group(compose_cfg):
    with pytest.raises(ConfigError) as exc:
        to_objects(compose_cfg("task.dataset=???"))
    assert str(exc.value) == "task: Structured config of type `CoraTaskConfig` has missing mandatory value: dataset"


def test_register_schemas_stores_every_option_and_is_idempotent():
    register_schemas()
    register_schemas()
    repo = ConfigStore.instance().repo
    for group, reg in REGISTRIES.items():
        for name in reg.entries:
            assert f"{name}_schema.yaml" in repo[group], (group, name)


def test_package_header_of_a_yaml_option(tmp_path):
    task = tmp_path / "task.yaml"
    task.write_text("# @package _global_\n# a comment\ndefaults:\n  - x\n")
    assert _package(task) == "_global_"
    plain = tmp_path / "plain.yaml"
    plain.write_text("# just a comment\nname: x\n# @package _global_\n")
    assert _package(plain) is None  # only a header counts, before the first key


# -- effective_config ------------------------------------------------------------------------------
def _config(lam: float) -> dict:
    return {"seed": 3, "resume": None,
            "train": {"name": "cora", "epochs": 200, "lr": 0.005, "threads": 1, "checkpoint_every": 50, "log_every": 10},
            "loss": {"name": "length", "lam": lam, "delay": 100, "ramp": 50},
            "channel": {"name": "discrete", "levels": 16},
            "data": {"root": "outputs/data"}, "logger": {"name": "wandb", "mode": "offline"}, "hydra": {"x": 1}}


def test_effective_config_drops_run_keys_and_the_schedule_at_lam_0():
    assert set(RUN_KEYS) == {"threads", "checkpoint_every", "log_every"}
    out = effective_config(_config(0.0))
    assert out == {"train": {"name": "cora", "epochs": 200, "lr": 0.005},
                   "loss": {"name": "length", "lam": 0.0},
                   "channel": {"name": "discrete", "levels": 16}}  # no seed, data, logger, hydra


def test_effective_config_keeps_the_schedule_at_lam_above_0():
    out = effective_config(_config(0.1))
    assert out["loss"] == {"name": "length", "lam": 0.1, "delay": 100, "ramp": 50}
    assert out["train"] == {"name": "cora", "epochs": 200, "lr": 0.005}


def test_effective_config_of_the_objects_equals_that_of_the_composed_config(compose_cfg):
    from omegaconf import OmegaConf

    cfg = compose_cfg("loss.delay=5", "train.threads=2")
    objs = to_objects(cfg)
    plain = OmegaConf.to_container(cfg, resolve=True)
    as_dicts = {g: dataclasses.asdict(o) if dataclasses.is_dataclass(o) else dict(o) for g, o in objs.items()}
    assert effective_config(plain) == effective_config(as_dicts)
    assert "delay" not in effective_config(plain)["loss"] and "threads" not in effective_config(plain)["train"]
    # an unknown option name (a plugin not loaded here) still loses the run keys
    assert effective_config({"train": {"name": "nope", "threads": 1, "steps": 3}}) == {"train": {"name": "nope", "steps": 3}}


def test_keys_added_later_leave_the_effective_config_at_their_defaults():
    """env.comm = 0, model.rate_prior = null and model.prior_contexts without a side prior change nothing,
    so runs from before those keys existed group with runs after."""
    from composing import compose_config

    vmas = effective_config(compose_config("task=vmas"))
    assert "comm" not in vmas["env"] and effective_config(compose_config("task=vmas", "env.comm=4",
                                                                         "channel=none"))["env"]["comm"] == 4
    cora = effective_config(compose_config("task=cora"))["model"]
    assert "rate_prior" not in cora and "prior_contexts" not in cora
    side = effective_config(compose_config("task=cora", "model.prior=side", "model.rate_prior=dithered"))["model"]
    assert (side["rate_prior"], side["prior_contexts"]) == ("dithered", 8)
