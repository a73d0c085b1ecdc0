"""Teams of N agents on the VMAS task: dcomm's ``team_reference`` (each agent's goal seen only by another
agent) passes ``check_env_specs`` at N = 2..16; with ``channel=none`` nothing of one agent's private goal
reaches another at N = 4, whatever the topology and receiver; the bits of each sender are counted exactly;
k nearest by position reads VMAS's positions; a tiny run trains at N = 4; bad team configs are one line."""

from __future__ import annotations

import math

import pytest
import torch
from tensordict import TensorDict
from torchrl.envs.utils import check_env_specs

from dcomm.bits.symbol_code import code_length
from dcomm.channels import CHANNELS
from dcomm.rl.keys import LOGITS, MESSAGE, MSG_BITS, MSG_SYMBOLS, OBS, POSITION, RECEIVED
from dcomm.runner import run
from dcomm.tasks.vmas.bits import sender_bits
from dcomm.tasks.vmas.config import VmasConfig
from dcomm.tasks.vmas.task import _rollout, build_agents, make_env
from dcomm.tasks.vmas.team_reference import obs_size
from torchrl.envs.utils import ExplorationType

TEAM = ["task=vmas", "env.scenario=team_reference", "env.kwargs.n_agents=4", "env.num_envs=4", "env.max_steps=5",
        "train.steps_per_update=5", "train.env_steps=40", "train.eval_every=20", "train.threads=1", "model.hidden=16",
        "model.critic_hidden=16", "model.message_size=3", "train.ppo_epochs=2", "logger=csv"]


def team_env(agents: int, num_envs: int = 4, seed: int = 0, positions: bool = False, **kwargs):
    return make_env(VmasConfig("vmas", "team_reference", num_envs, 5, kwargs={"n_agents": agents, **kwargs}), seed,
                    positions=positions)


def policy_of(compose, env, channel: str, *overrides: str):
    torch.manual_seed(0)
    objs = compose(*TEAM, f"channel={channel}", *overrides)
    return build_agents(objs, env, CHANNELS.build(objs["channel"]))


@pytest.mark.parametrize("agents", [2, 4, 8, 16])
def test_team_reference_passes_check_env_specs_at_every_team_size(agents):
    env = team_env(agents)
    check_env_specs(env)
    assert env.full_observation_spec["agents", "observation"].shape == (4, agents, obs_size(3))
    assert env.full_action_spec["agents", "action"].space.n == 9
    with_pos = team_env(agents, positions=True)
    check_env_specs(with_pos)
    td = with_pos.rollout(3)
    assert torch.equal(td["next", POSITION][:, -1, 1], with_pos._env.world.agents[1].state.pos)


@pytest.mark.parametrize("shared", [True, False])
def test_each_agent_sees_the_next_agents_goal_never_its_own_and_all_share_the_mean_distance(shared):
    env = team_env(4, num_envs=16, landmarks=5, shared_reward=shared)
    td = env.reset()
    scenario, agents = env._env.scenario, env._env.world.agents
    assert len(torch.unique(scenario.goal, dim=0)) > 1  # goals drawn per environment
    lm = torch.stack([m.state.pos for m in env._env.world.landmarks], 1)
    rows = torch.arange(16)
    for i in range(4):
        assert torch.equal(td[OBS][:, i, :2], agents[i].state.pos)
        assert torch.equal(td[OBS][:, i, -2:], lm[rows, scenario.goal[:, (i + 1) % 4]])
    want = -torch.stack([(a.state.pos - lm[rows, scenario.goal[:, j]]).norm(dim=-1) for j, a in enumerate(agents)], 1)
    rewards = torch.stack([scenario.reward(a) for a in agents], 1)
    torch.testing.assert_close(rewards, want.mean(-1, keepdim=True).expand(16, 4) if shared else want)


@pytest.mark.parametrize("overrides", [(), ("model.receiver=mean",), ("model.topology=all", "model.receiver=attention"),
                                       ("model.topology=knearest", "model.k=2", "model.receiver=attention")])
def test_at_n4_a_goal_reaches_no_other_agent_but_through_the_channel(compose, overrides):
    """Change agent 2's goal: only agent 1's observation changes; with channel=none no other agent's logits
    move (so nothing reaches them but the channel), with channel=real they do."""
    env = team_env(4, num_envs=8, positions=True)
    td = env.reset()
    scenario, agents = env._env.scenario, env._env.world.agents
    obs = td[OBS].clone()
    scenario.goal[:, 2] = (scenario.goal[:, 2] + 1) % 3
    changed = torch.stack([scenario.observation(a) for a in agents], 1)
    sender, others = 1, [0, 2, 3]
    assert not torch.equal(changed[:, sender], obs[:, sender]) and torch.equal(changed[:, others], obs[:, others])
    for name, moves in (("none", False), ("real", True)):
        policy = policy_of(compose, env, name, *overrides)[1]
        before = policy(TensorDict({OBS: obs, POSITION: td[POSITION]}, [8]))[LOGITS][:, others]
        after = policy(TensorDict({OBS: changed, POSITION: td[POSITION]}, [8]))[LOGITS][:, others]
        assert (not torch.equal(before, after)) == moves, name


@pytest.mark.parametrize("receiver", ["slots", "mean", "attention"])
def test_an_agent_alone_acts_as_it_does_in_the_team(compose, receiver):
    """Execution runs each agent's half alone (``index``): its logits equal the team's pass."""
    env = team_env(4)
    policy = policy_of(compose, env, "real", f"model.receiver={receiver}", "model.topology=all")[1]
    td = policy(TensorDict({OBS: env.reset()[OBS]}, [4]))
    h, _ = policy.speak(td[OBS])
    for i in range(4):
        torch.testing.assert_close(policy.act(h[:, i], td[RECEIVED][:, i], index=i), td[LOGITS][:, i])


def test_bits_are_counted_per_sender_exactly_on_a_tiny_rollout(compose):
    env = team_env(4, num_envs=3)
    actor, policy, _ = policy_of(compose, env, "discrete", "channel.levels=4")
    torch.manual_seed(1)
    td = _rollout(env, actor, ExplorationType.RANDOM)  # (3 envs, 5 steps), 4 agents: 12 sender episodes
    fit = _rollout(team_env(4, num_envs=3, seed=7), actor, ExplorationType.RANDOM)
    bits = sender_bits(td, policy, fit)
    symbols = td[MSG_SYMBOLS]  # (3, 5, 4, n)
    assert torch.equal(td[MSG_BITS], code_length(symbols + 1).sum(-1).float())  # floor(log2(k + 1)) a symbol
    assert bits["payload_bits_per_episode"] == float(code_length(symbols + 1).sum()) / 12
    assert bits["framed_bits_per_episode"] == policy.channel.wire_bits(symbols) / 12
    assert bits["receivers_per_message"] == 2.0  # the ring: each agent is heard by its two neighbours
    changes = (symbols[:, 1:] != symbols[:, :-1]).any(-1).sum()  # send on change, per sender episode
    assert bits["messages_sent_per_episode"] == float(12 + changes) / 12 and bits["steps_per_episode"] == 5
    assert bits["on_change_bits_per_episode"] > 0 and bits["huffman_bits_per_message"] > 0
    assert 0 < bits["entropy_bits_per_message"] and math.isfinite(bits["huffman_repeat_bits_per_message"])
    real = sender_bits(_rollout(env, *policy_of(compose, env, "real")[:1], ExplorationType.RANDOM),
                       policy_of(compose, env, "real")[1])
    assert real["payload_bits_per_episode"] == 32 * 3 * 5 and real["framed_bits_per_episode"] == 32 * 3 * 5
    assert "on_change_bits_per_episode" not in real  # real values: no symbols to code
    assert MESSAGE in td.keys(True, True)


@pytest.mark.parametrize("overrides", [("model.receiver=mean",),
                                       ("model.topology=knearest", "model.k=2", "model.receiver=attention")])
def test_a_team_of_four_trains_and_reports_bits_per_sender(tmp_path, compose, overrides):
    metrics = run(compose(*TEAM, "channel=discrete", "channel.levels=4", *overrides), tmp_path / "team", seed=0)
    assert metrics["scenario"] == "team_reference" and metrics["agents"] == 4 and metrics["env_steps"] == 40
    assert math.isfinite(metrics["eval_return"]) and metrics["eval_return"] < 0
    per_message = metrics["eval_payload_bits_per_message"]
    assert metrics["eval_payload_bits_per_episode"] == pytest.approx(5 * per_message)  # 5 steps, never ends early
    assert metrics["eval_on_change_bits_per_episode"] > 0 and metrics["eval_receivers_per_message"] == 2.0


@pytest.mark.parametrize("overrides, words", [
    (("model.k=2",), "model.k (how many nearest agents each one hears) goes with model.topology=knearest"),
    (("model.topology=knearest",), "model.k (how many nearest agents"),
    (("model.receiver=max",), "model.receiver must be one of slots, mean, attention"),
    (("env.kwargs.n_agent=4",), "env.kwargs of team_reference must be one of n_agents, landmarks"),
    (("env.kwargs.n_agents=1",), "env.kwargs.n_agents must be an integer >= 2"),
    (("+env.kwargs.shared_reward=3",), "env.kwargs.shared_reward must be true or false"),
    (("env=pettingzoo", "env.kwargs={}", "model.topology=knearest", "model.k=1"),
     "model.topology=knearest reads the agents' positions, which only VMAS envs expose"),
])
def test_a_bad_team_config_is_one_line(compose, overrides, words):
    from dcomm.config import ConfigError

    with pytest.raises(ConfigError, match=words.replace("(", r"\(").replace(")", r"\)")) as info:
        compose(*TEAM, *overrides)
    assert "\n" not in str(info.value)


def test_k_nearest_beyond_the_team_is_one_line(compose):
    env = team_env(4)
    with pytest.raises(ValueError, match=r"needs model.k, an integer in 1..3") as info:
        policy_of(compose, env, "real", "model.topology=knearest", "model.k=4")
    assert "\n" not in str(info.value)


def test_a_team_run_resumes_as_the_uninterrupted_one(tmp_path, monkeypatch, compose, interrupt):
    import dcomm.tasks.vmas.task as vmas_task

    objs = compose(*TEAM, "channel=discrete", "channel.levels=4", "model.receiver=attention", "train.checkpoint_every=2",
                   "train.env_steps=120")
    full = run(objs, tmp_path / "full", seed=1)
    interrupt(vmas_task, "update", at_call=5)
    with pytest.raises(KeyboardInterrupt):
        run(objs, tmp_path / "cut", seed=1)
    monkeypatch.undo()
    resumed = run(objs, tmp_path / "cut", seed=1, resume=True)
    wall = ("train_seconds", "env_steps_per_s")
    assert {k: v for k, v in resumed.items() if k not in wall} == {k: v for k, v in full.items() if k not in wall}
