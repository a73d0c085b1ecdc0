"""examples/factory_env: a multi-agent env of one's own, named by ``env.factory``: it passes
``check_env_specs`` alone and in dcomm's one group, its private symbols cross only through the channel
(``channel=none``: nothing of one agent's symbol reaches the other's policy), it trains through the
``dcomm`` command and evaluates again by ``dcomm-eval``; a bad path is one line before anything is written."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import pytest
import torch
from tensordict import TensorDict
from torchrl.envs.utils import check_env_specs

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
FACTORY = "factory_env.envs:make_env"
TINY = ["task=vmas", "env=factory", f"env.factory={FACTORY}", "env.num_envs=4", "env.max_steps=5",
        "train.steps_per_update=5", "train.env_steps=100", "train.eval_every=50", "train.threads=1", "model.hidden=16",
        "model.critic_hidden=16", "model.message_size=3", "train.ppo_epochs=2", "logger=csv"]


@pytest.fixture
def examples_on_path(monkeypatch):
    """``examples/`` on ``sys.path``, as ``PYTHONPATH=examples`` puts it; the example unloaded afterwards."""
    monkeypatch.syspath_prepend(str(EXAMPLES))
    yield
    for name in [m for m in sys.modules if m == "factory_env" or m.startswith("factory_env.")]:
        del sys.modules[name]


def test_the_example_env_passes_check_env_specs_alone_and_in_one_group(examples_on_path):
    from factory_env.envs import make_env

    from dcomm.tasks.vmas.config import FactoryConfig

    check_env_specs(make_env(num_envs=3, seed=0, symbols=5))
    env = FactoryConfig("factory", FACTORY, 3, 4, kwargs={"symbols": 5}).make(0)
    check_env_specs(env)
    assert env.full_observation_spec["agents", "observation"].shape == (3, 2, 5)
    td = env.rollout(6, break_when_any_done=False)
    assert td["next", "done"][..., 0].sum(1).tolist() == [1, 1, 1]  # the env never ends: dcomm cuts at 4


def test_a_private_symbol_reaches_the_partner_only_through_the_channel(examples_on_path, compose):
    from dcomm.channels import CHANNELS
    from dcomm.rl.keys import LOGITS, OBS
    from dcomm.tasks.vmas.config import FactoryConfig
    from dcomm.tasks.vmas.task import build_agents

    env = FactoryConfig("factory", FACTORY, 8, 4).make(0)
    obs = env.reset()[OBS]
    changed = obs.clone()
    changed[:, 0] = obs[:, 0].roll(1, -1)  # agent 0's symbol, another one
    assert torch.equal(changed[:, 1], obs[:, 1])
    for name, moves in (("none", False), ("real", True)):
        torch.manual_seed(0)
        objs = compose(*TINY, f"channel={name}")
        policy = build_agents(objs, env, CHANNELS.build(objs["channel"]))[1]
        before = policy(TensorDict({OBS: obs}, [8]))[LOGITS][:, 1]
        after = policy(TensorDict({OBS: changed}, [8]))[LOGITS][:, 1]
        assert (not torch.equal(before, after)) == moves, name


def test_the_example_env_trains_through_the_cli_and_evaluates_again(tmp_path, dcomm_main, examples_on_path):
    proc = dcomm_main(*TINY, "channel=discrete", "channel.levels=4", "progress=false")
    assert proc.returncode == 0, proc.stderr[-3000:]
    run = tmp_path / "run"
    metrics = json.loads((run / "metrics.json").read_text())
    assert metrics["scenario"] == FACTORY and metrics["agents"] == 2 and metrics["env_steps"] == 100
    assert 0 <= metrics["eval_return"] <= 5 and metrics["eval_payload_bits_per_message"] > 0
    assert metrics["config"]["env"] == {"name": "factory", "factory": FACTORY, "num_envs": 4, "max_steps": 5}

    from dcomm.deploy.cli import eval_main

    assert eval_main([str(run), "--episodes", "3", "--out", str(tmp_path / "eval.json")]) == 0
    again = json.loads((tmp_path / "eval.json").read_text())
    assert len(again["episodes"]) == 3 and math.isfinite(again["mean_return"]) and again["frame_bits"] > 0


@pytest.mark.parametrize("path, needles", [
    ("factory_env.envs:nope", ("env.factory=factory_env.envs:nope", "has no attribute 'nope'")),
    ("factory_env.envs:AGENTS", ("factory_env.envs.AGENTS is not callable",)),
    ("factory_envs.envs:make_env", ("no module named 'factory_envs'", "PYTHONPATH")),
    ("factory_env.envs:TellMeYours._draw", ("factory_env.envs.TellMeYours._draw must take num_envs=..., seed=...",)),
])
def test_a_bad_factory_is_one_line_before_anything_is_written(tmp_path, dcomm_main, assert_one_line_error,
                                                              assert_nothing_written, examples_on_path, path, needles):
    proc = dcomm_main(*TINY, f"env.factory={path}")
    assert proc.returncode == 2
    assert_one_line_error(proc, *needles)
    assert_nothing_written(tmp_path)


def test_a_factory_that_returns_the_wrong_thing_is_one_line(examples_on_path, monkeypatch):
    import factory_env.envs as envs

    from dcomm.tasks.vmas.config import FactoryConfig
    from dcomm.tasks.vmas.envs import EnvError

    monkeypatch.setattr(envs, "make_env", lambda num_envs, seed: "not an env")
    with pytest.raises(EnvError, match=r"^env.factory=factory_env.envs:make_env returned a str, expected a "
                                       r"torchrl.envs.EnvBase$"):
        FactoryConfig("factory", FACTORY, 2, 4).make(0)
    monkeypatch.setattr(envs, "make_env", lambda num_envs, seed: envs.TellMeYours(num_envs + 1))
    with pytest.raises(EnvError, match=r"batch_size \(3,\), expected \(2,\)"):
        FactoryConfig("factory", FACTORY, 2, 4).make(0)
