"""The VMAS tasks (``dcomm.tasks.vmas``): dcomm's scenarios pass ``check_env_specs``, draw goals per
environment, and keep each agent's private goal out of the other's observation, so it crosses only
through the channel; the task's run, its bits, its one-line config errors and its exact resume."""

from __future__ import annotations

import math

import pytest
import torch
from tensordict import TensorDict
from torchrl.envs.utils import check_env_specs

import dcomm.tasks.vmas.task as vmas_task
from dcomm.channels import CHANNELS
from dcomm.checkpoint import CHECKPOINT, load_checkpoint
from dcomm.bits.framed import encode_stream
from dcomm.bits.ans import HEADER_BITS
from dcomm.rl.keys import LOGITS, OBS
from dcomm.rl.onpolicy import passes
from dcomm.runner import run
from dcomm.tasks.vmas import MlpCommModelConfig, VmasConfig, make_env
from dcomm.tasks.vmas.task import env_comm_bits
from dcomm.tasks.vmas.agents import make_agents
from dcomm.tasks.vmas.scenarios import COLOURS, OBS_SIZE, SCENARIOS
from dcomm.rl.comm import Topology

VMAS = ["task=vmas", "env.num_envs=8", "env.max_steps=6", "train.steps_per_update=3", "train.env_steps=240",
        "train.eval_every=48", "train.threads=1", "model.hidden=16", "model.critic_hidden=16",
        "model.message_size=3", "logger=csv"]


def env_of(scenario: str, num_envs: int = 16, seed: int = 0, max_steps: int = 10):
    return make_env(VmasConfig("vmas", scenario, num_envs, max_steps), seed)


@pytest.mark.parametrize("scenario", list(SCENARIOS))
def test_every_scenario_env_passes_check_env_specs(scenario):
    env = env_of(scenario)
    check_env_specs(env)
    assert env.full_observation_spec["agents", "observation"].shape == (16, 2, OBS_SIZE)
    assert env.full_action_spec["agents", "action"].space.n == 9


@pytest.mark.parametrize("scenario", list(SCENARIOS))
def test_with_the_envs_own_communication_each_agent_hears_its_partners_last_symbol(scenario):
    """env.comm = C: a move and a symbol per flat action (9 C choices), and the observation ends with the
    one-hot of the symbol the partner chose at the last step (the reference arm's channel)."""
    env = make_env(VmasConfig("vmas", scenario, 8, 6, comm=4), 0)
    check_env_specs(env)
    assert env.full_observation_spec["agents", "observation"].shape == (8, 2, OBS_SIZE + 4)
    assert env.full_action_spec["agents", "action"].space.n == 9 * 4
    td = env.rollout(5)
    symbols = td["agents", "action"] % 4  # (env, step, agent); VMAS's flat action: move * C + symbol
    heard = td["next", "agents", "observation"][..., -4:]
    assert torch.equal(heard, torch.nn.functional.one_hot(symbols.flip(-1), 4).float())
    assert torch.equal(td["agents", "observation"][:, 0, :, -4:], torch.zeros(8, 2, 4))  # nothing said yet


@pytest.mark.parametrize("scenario", list(SCENARIOS))
def test_goals_are_drawn_per_environment_and_redrawn_at_its_own_reset(scenario):
    env = env_of(scenario, num_envs=64)
    env.reset()
    goal = env._env.scenario.goal.clone()
    assert len(torch.unique(goal, dim=0)) > 1  # not one goal for the whole batch
    env._env.reset_at(3)
    after = env._env.scenario.goal
    keep = torch.arange(64) != 3
    assert torch.equal(after[keep], goal[keep])
    colours = torch.tensor(COLOURS)
    obs = env._env.scenario.observation(env._env.world.agents[0])
    assert torch.equal(obs[:, -3:], colours[after[:, 0]])


def test_reference_reward_is_the_distance_of_each_agent_to_the_goal_its_partner_knows():
    env = env_of("simple_reference")
    env.reset()
    sc, (a0, a1) = env._env.scenario, env._env.world.agents
    lm = torch.stack([lmk.state.pos for lmk in env._env.world.landmarks], 1)
    rows = torch.arange(16)
    want = -((a1.state.pos - lm[rows, sc.goal[:, 0]]).norm(dim=-1) + (a0.state.pos - lm[rows, sc.goal[:, 1]]).norm(dim=-1))
    torch.testing.assert_close(sc.reward(a0), want)
    torch.testing.assert_close(sc.reward(a1), want)


@pytest.mark.parametrize("scenario, sender, receiver", [("simple_reference", 0, 1), ("simple_reference", 1, 0),
                                                        ("simple_speaker_listener", 0, 1)])
def test_a_receivers_input_carries_the_senders_goal_only_through_the_channel(scenario, sender, receiver):
    """Change only the goal the sender knows: its observation changes, the receiver's does not; the
    receiver's action logits move with the real channel and stay exactly put with none."""
    env = env_of(scenario)
    td = env.reset()
    sc = env._env.scenario
    column = 0 if scenario == "simple_speaker_listener" else sender
    obs = td[OBS].clone()
    sc.goal[:, column] = (sc.goal[:, column] + 1) % 3
    changed = torch.stack([sc.observation(a) for a in env._env.world.agents], 1)
    assert not torch.equal(changed[:, sender], obs[:, sender])
    assert torch.equal(changed[:, receiver], obs[:, receiver])
    defaults = SCENARIOS[scenario]
    topology = Topology.build(defaults.topology, 2, defaults.edges)
    for name, moves in (("real", True), ("none", False)):
        torch.manual_seed(0)
        channel = CHANNELS.build(CHANNELS[name].config())
        actor, policy, _ = make_agents(OBS_SIZE, 9, 2, channel, MlpCommModelConfig("mlpcomm", hidden=16),
                                       topology, defaults.share_params)
        before = policy(TensorDict({OBS: obs}, [16]))[LOGITS][:, receiver]
        after = policy(TensorDict({OBS: changed}, [16]))[LOGITS][:, receiver]
        assert (not torch.equal(before, after)) == moves, name


def test_the_speaker_cannot_move():
    env = env_of("simple_speaker_listener")
    td = env.reset()
    start = env._env.world.agents[0].state.pos.clone()
    td["agents", "action"] = torch.full((16, 2), 8)
    for _ in range(3):
        td = env.step(td)
    assert torch.equal(env._env.world.agents[0].state.pos, start)
    assert not torch.equal(env._env.world.agents[1].state.pos, td["agents", "observation"][:, 1, :2])  # vel != pos


# -- the task -------------------------------------------------------------------------------------------
@pytest.mark.parametrize("channel", ["discrete", "real"])
def test_a_run_writes_return_and_bits_per_message(tmp_path, compose, channel):
    metrics = run(compose(*VMAS, f"channel={channel}"), tmp_path / channel, seed=0)
    assert metrics["task"] == "vmas" and metrics["scenario"] == "simple_reference"
    assert metrics["env_steps"] == 240 and metrics["updates"] == 10
    assert metrics["eval_episodes"] == 8 and math.isfinite(metrics["eval_return"]) and metrics["eval_return"] < 0
    messages = 8 * 6 * 2  # envs x steps x agents
    if channel == "real":
        assert metrics["eval_payload_bits_per_message"] == 32 * 3
        assert metrics["eval_framed_bits_per_message"] == 32 * 3  # float32 values, as the real channel counts them
    else:  # the channel's Elias-gamma stream: 2 L + 1 bits per element, one header, padded to bytes
        payload = metrics["eval_payload_bits_per_message"] * messages
        body = 2 * payload + 3 * messages
        assert metrics["eval_framed_bits_per_message"] * messages == pytest.approx(
            8 * (len(encode_stream(torch.zeros(0, dtype=torch.long), 16)) + math.ceil(body / 8)), abs=1e-6)


def test_the_envs_own_communication_is_a_reference_arm_that_sends_nothing_through_dcomm(tmp_path, compose):
    metrics = run(compose(*VMAS, "channel=none", "env.comm=4"), tmp_path / "comm", seed=0)
    assert metrics["eval_episodes"] == 8 and math.isfinite(metrics["eval_return"])
    assert metrics["eval_payload_bits_per_message"] == 0 and metrics["eval_framed_bits_per_message"] == 0
    assert metrics["eval_env_comm_fixed_bits_per_message"] == 2  # its own symbols, counted apart: 4 symbols
    assert 0 < metrics["eval_env_comm_coded_bits_per_message"] <= 2 + (HEADER_BITS + 32) / (8 * 2 * 6)  # 8 envs, 6 steps, 2 agents


def test_the_envs_own_symbols_are_counted_as_a_fixed_length_code_and_as_one_coded_stream():
    """Flat actions ``move * C + symbol``: the symbols are the actions modulo C; the coded stream costs
    their empirical entropy per symbol, plus its header and at most one 32-bit word of the coder."""
    torch.manual_seed(0)
    symbols = torch.multinomial(torch.tensor([0.7, 0.2, 0.1, 0.0, 0.0]), 4000, replacement=True)
    bits = env_comm_bits((torch.randint(0, 9, (4000,)) * 5 + symbols).view(100, 20, 2), 5)
    assert bits["env_comm_fixed_bits_per_message"] == 3
    p = torch.bincount(symbols, minlength=5).double() / 4000
    entropy = float(-(p[p > 0] * p[p > 0].log2()).sum())
    coded = bits["env_comm_coded_bits_per_message"] * 4000 - HEADER_BITS
    assert entropy * 4000 <= coded <= entropy * 4000 * 1.01 + 32


def test_a_bad_scenario_or_topology_is_one_line(compose):
    from dcomm.config import ConfigError

    for override, words in (("env.scenario=simple_nope", "env.scenario must be one of"),
                            ("env.comm=4", "env.comm=4 is the env's own communication, a reference arm: use it "
                                           "with channel=none"),
                            ("env.comm=1", "env.comm must be 0"),
                            ("model.topology=star", "model.topology must be null or one of"),
                            ("model.topology=graph", "model.edges")):
        with pytest.raises(ConfigError, match=words) as info:
            compose(*VMAS, override)
        assert "\n" not in str(info.value)


def test_resume_matches_the_uninterrupted_run(tmp_path, monkeypatch, compose, interrupt):
    objs = compose(*VMAS, "channel=discrete", "train.checkpoint_every=3")
    full = run(objs, tmp_path / "full", seed=2)
    interrupt(vmas_task, "update", at_call=8)
    with pytest.raises(KeyboardInterrupt):
        run(objs, tmp_path / "cut", seed=2)
    assert load_checkpoint(tmp_path / "cut" / CHECKPOINT, "vmas")["task"]["loop"]["updates"] == 6
    monkeypatch.undo()
    resumed = run(objs, tmp_path / "cut", seed=2, resume=True)
    wall = ("train_seconds", "env_steps_per_s")
    assert {k: v for k, v in resumed.items() if k not in wall} == {k: v for k, v in full.items() if k not in wall}


@pytest.mark.parametrize("channel", ["discrete", "bernoulli", "gumbel"])
def test_ppos_first_epoch_replays_the_rollouts_policy_exactly(compose, channel):
    """The loss rebuilds every message from the stored noise (and samples), so before any step the
    policy it scores is the one that acted: the log ratio of every action is exactly 0, on the whole
    batch and on a shuffled minibatch of its env steps."""
    task = vmas_task.VmasTask(compose(*VMAS, f"channel={channel}"), seed=0)
    try:
        batch = vmas_task.expand_done(task.next_batch())
        key = task.loss_module.tensor_keys.sample_log_prob
        log_weight = task.loss_module._log_weight(batch.clone(), batch[key].shape)[0]
        assert log_weight.numel() == batch[key].numel() == 8 * 3 * 2  # envs x steps x agents
        assert torch.equal(log_weight.detach(), torch.zeros_like(log_weight))
        with torch.no_grad():
            task.gae(batch)
        part = next(passes(batch, 1, 10))  # a shuffled minibatch of env steps (train.minibatch_size)
        log_weight = task.loss_module._log_weight(part.clone(), part[key].shape)[0]
        assert log_weight.numel() == 10 * 2 and torch.equal(log_weight.detach(), torch.zeros_like(log_weight))
    finally:
        task.collector.shutdown()
