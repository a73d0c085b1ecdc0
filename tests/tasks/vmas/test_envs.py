"""Any multi-agent env as the VMAS task's env (``dcomm.tasks.vmas.envs``): VMAS's own scenarios by name with
their keyword arguments, PettingZoo's MPE envs through TorchRL's ``PettingZooEnv``, each in one agent group
that passes ``check_env_specs``; the env's own communication is off unless ``env.comm`` asks for it, and per
family, with ``channel=none``, changing one agent's private information changes nothing another agent's
policy sees. A user's own env (``env.factory``) is tested in ``tests/examples/test_factory_env.py``."""

from __future__ import annotations

import math

import pytest
import torch
from tensordict import TensorDict
from torchrl.envs.utils import ExplorationType, check_env_specs, set_exploration_type

from dcomm.channels import CHANNELS
from dcomm.rl.keys import LOGITS, OBS
from dcomm.runner import run
from dcomm.tasks.vmas.config import PettingZooConfig, VmasConfig
from dcomm.tasks.vmas.envs import EnvError
from dcomm.tasks.vmas.task import build_agents
from dcomm.tasks.vmas.team import OneGroup

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")

TINY = ["task=vmas", "env.num_envs=4", "env.max_steps=5", "train.steps_per_update=5", "train.env_steps=40",
        "train.eval_every=20", "train.threads=1", "model.hidden=16", "model.critic_hidden=16", "model.message_size=3",
        "train.ppo_epochs=2", "logger=csv"]


def policy_of(compose, env, channel: str, *overrides: str):
    """The policy of a run on ``env`` whose messages take ``channel``, weights seeded."""
    torch.manual_seed(0)
    objs = compose(*TINY, f"channel={channel}", *overrides)
    channel_obj = CHANNELS.build(objs["channel"])
    return build_agents(objs, env, channel_obj)[1]


def receivers_unmoved(compose, env, obs: torch.Tensor, changed: torch.Tensor, sender: int, *overrides: str) -> None:
    """``changed`` differs from ``obs`` in the sender's row only; every other agent's logits stay exactly put
    with ``channel=none`` and move with ``channel=real`` (so the test would see a path if there were one)."""
    others = [i for i in range(obs.shape[-2]) if i != sender]
    assert not torch.equal(changed[:, sender], obs[:, sender])
    assert torch.equal(changed[:, others], obs[:, others])
    for name, moves in (("none", False), ("real", True)):
        policy = policy_of(compose, env, name, *overrides)
        b = obs.shape[0]
        before = policy(TensorDict({OBS: obs}, [b]))[LOGITS][:, others]
        after = policy(TensorDict({OBS: changed}, [b]))[LOGITS][:, others]
        assert (not torch.equal(before, after)) == moves, name


# -- VMAS's own scenarios -------------------------------------------------------------------------------
def test_a_vmas_scenario_by_name_takes_its_own_keyword_arguments():
    env = VmasConfig("vmas", "navigation", 4, 6, kwargs={"n_agents": 4}).make(0)
    check_env_specs(env)
    assert env.full_observation_spec["agents", "observation"].shape[:2] == (4, 4)
    assert env.full_action_spec["agents", "action"].space.n == 9


def test_vmas_navigation_a_goal_reaches_no_other_agent_without_the_channel(compose):
    """Agent 0's goal is its own: moving it changes agent 0's observation only, and with channel=none the
    other agents' logits stay exactly put."""
    env = VmasConfig("vmas", "navigation", 8, 6, kwargs={"n_agents": 3}).make(0)
    td = env.reset()
    scenario, agents = env._env.scenario, env._env.world.agents
    agents[0].goal.set_pos(agents[0].goal.state.pos + 0.3, batch_index=None)
    changed = torch.stack([scenario.observation(a) for a in agents], 1)
    receivers_unmoved(compose, env, td[OBS], changed, 0, "env.scenario=navigation", "env.kwargs.n_agents=3")


def test_vmas_own_communication_is_silenced_unless_env_comm_keeps_it():
    """VMAS's simple_reference talks through dim_c = 10 (in a config the name means dcomm's version, so
    VMAS's is built here directly): silenced, no agent has a communication action and what each hears of
    the other stays zeros; with env.comm=true the 9 x 10 flat actions and the heard values are VMAS's."""
    from types import SimpleNamespace

    from dcomm.tasks.vmas.envs import vmas_env

    for comm, actions in ((False, 9), (True, 90)):
        cfg = SimpleNamespace(scenario="simple_reference", ours=False, num_envs=4, max_steps=6, comm=comm, kwargs={})
        env = vmas_env(cfg, 0)
        check_env_specs(env)
        assert env.full_action_spec["agents", "action"].space.n == actions
        torch.manual_seed(0)
        heard = env.rollout(5)["next", "agents", "observation"][..., -10:]  # the partner's state.c
        assert bool(heard.abs().sum() > 0) == comm


def test_a_heterogeneous_vmas_scenario_is_one_group():
    env = VmasConfig("vmas", "simple_tag", 4, 5).make(0)
    assert isinstance(env, OneGroup) and env.heterogeneous and env.n_agents == 4
    check_env_specs(env)


@pytest.mark.parametrize("cfg, needles", [
    (VmasConfig("vmas", "navigation", 2, 5, kwargs={"n_agentz": 3}),
     ("env.kwargs={'n_agentz': 3} (VMAS's navigation)", "passed but not used by the scenario")),
    (VmasConfig("vmas", "navigation", 2, 5, comm=True), ("env.comm=true", "no communication of its own")),
    (PettingZooConfig("pettingzoo", "simple_nope_v3", 2, 5), ("env.scenario=simple_nope_v3", "no module mpe2.")),
    (PettingZooConfig("pettingzoo", "simple_reference_v3", 2, 5, kwargs={"foo": 1}),
     ("env.kwargs={'foo': 1} (simple_reference_v3)", "unexpected keyword argument 'foo'")),
])
def test_a_bad_env_is_one_line(cfg, needles):
    with pytest.raises(EnvError) as info:
        cfg.make(0)
    assert all(n in str(info.value) for n in needles) and "\n" not in str(info.value), str(info.value)


def test_an_unknown_vmas_scenario_lists_vmas_scenarios(compose):
    from dcomm.config import ConfigError

    with pytest.raises(ConfigError, match="env.scenario must be one of simple_reference, simple_speaker_listener, ") as e:
        compose(*TINY, "env.scenario=simple_nope")
    assert "navigation" in str(e.value) and "balance" in str(e.value) and "\n" not in str(e.value)


def test_a_vmas_scenario_trains_by_name_with_a_keyword_argument(tmp_path, compose):
    metrics = run(compose(*TINY, "env.scenario=navigation", "env.kwargs.n_agents=4", "channel=discrete",
                          "channel.levels=4"), tmp_path / "nav", seed=0)
    assert metrics["scenario"] == "navigation" and metrics["agents"] == 4 and metrics["env_steps"] == 40
    assert math.isfinite(metrics["eval_return"]) and metrics["eval_payload_bits_per_message"] > 0
    assert metrics["config"]["env"]["kwargs"] == {"n_agents": 4}


# -- PettingZoo: MPE from mpe2 ----------------------------------------------------------------------------
@pytest.mark.parametrize("scenario, agents, obs, actions", [("simple_reference_v3", 2, 21, 5),
                                                            ("simple_speaker_listener_v4", 2, 11, 5),
                                                            ("simple_world_comm_v3", 6, 34, 5)])
def test_mpe_envs_are_one_group_that_passes_check_env_specs(scenario, agents, obs, actions):
    env = PettingZooConfig("pettingzoo", scenario, 3, 4).make(0)
    check_env_specs(env)
    assert env.full_observation_spec["agents", "observation"].shape == (3, agents, obs)
    assert env.full_action_spec["agents", "action"].space.n == actions  # silenced: the moves only
    td = env.rollout(6, break_when_any_done=False)
    assert td["next", "done"][:, :, 0].sum(1).tolist() == [1, 1, 1]  # cut at max_steps = 4, then a new episode


def _mpe_worlds(env):
    return [e._env.unwrapped.world for e in env.env._envs]


def test_mpe_copies_are_seeded_apart():
    env = PettingZooConfig("pettingzoo", "simple_reference_v3", 3, 4).make(0)
    obs = env.reset()[OBS]
    assert not torch.equal(obs[0], obs[1])
    again = PettingZooConfig("pettingzoo", "simple_reference_v3", 3, 4).make(0).reset()[OBS]
    assert torch.equal(obs, again)


@pytest.mark.parametrize("comm", [False, True])
def test_mpe_say_reaches_the_listener_only_with_env_comm(comm):
    """The speaker's say is the MPE listener's only view of the goal: silenced (the default), two different
    says leave the listener's next observation identical; with env.comm=true it differs."""
    seen = []
    for say in (0, 2):
        env = PettingZooConfig("pettingzoo", "simple_speaker_listener_v4", 2, 4, comm=comm).make(0)
        td = env.reset()
        td["agents", "action"] = torch.tensor([[say, 1], [say, 1]])
        seen.append(env.step(td)["next", "agents", "observation"][:, 1])
    assert torch.equal(seen[0], seen[1]) != comm


@pytest.mark.parametrize("scenario, sender, receiver", [("simple_speaker_listener_v4", 0, 1),
                                                        ("simple_reference_v3", 0, 1)])
def test_mpe_private_goal_reaches_no_other_agent_without_the_channel(compose, scenario, sender, receiver):
    """Change the goal only the sender sees (MPE's goal_b: the speaker's target, or the landmark a
    simple_reference agent shows its partner): over a whole rollout of the team's policy with channel=none
    the receiver observes exactly the same, though the sender saw otherwise."""
    overrides = ("env=pettingzoo", f"env.scenario={scenario}", "env.num_envs=2", "env.max_steps=6")
    runs = []
    for shift in (0, 1):
        env = PettingZooConfig("pettingzoo", scenario, 2, 6).make(0)
        policy = policy_of(compose, env, "none", *overrides)
        td = env.reset()
        for world in _mpe_worlds(env):
            agent, landmarks = world.agents[sender], world.landmarks
            agent.goal_b = landmarks[(landmarks.index(agent.goal_b) + shift) % len(landmarks)]
        torch.manual_seed(1)
        runs.append(env.rollout(5, policy=_actor(policy), tensordict=_observe(env, td), auto_reset=False))
    a, b = runs
    assert not torch.equal(a["agents", "observation"][..., sender, :], b["agents", "observation"][..., sender, :])
    for key in (("agents", "observation"), ("next", "agents", "observation")):
        assert torch.equal(a[key][..., receiver, :], b[key][..., receiver, :])
    assert torch.equal(a["agents", "received"], torch.zeros_like(a["agents", "received"]))


def _observe(env, td):
    """``td`` with the agents' observations read again from the MPE worlds (after a change of their state),
    laid out as :class:`OneGroup` lays them out."""
    obs = torch.zeros_like(td["agents", "observation"])
    for n, copy in enumerate(env.env._envs):
        raw = copy._env.unwrapped
        for m in env.members:
            for i, name in enumerate(copy.group_map[m.group]):
                o = torch.as_tensor(raw.observe(name), dtype=torch.float32)
                obs[n, m.start + i, :o.numel()] = o
    td["agents", "observation"] = obs
    return td


def _actor(policy):
    """The policy, then an action sampled from each agent's logits."""
    from tensordict.nn import TensorDictModule, TensorDictSequential

    def sample(logits):
        return torch.distributions.Categorical(logits=logits).sample()

    return TensorDictSequential(policy, TensorDictModule(sample, in_keys=[LOGITS], out_keys=[("agents", "action")]))


def test_an_mpe_env_trains_through_the_task(tmp_path, compose):
    metrics = run(compose(*TINY, "env=pettingzoo", "env.scenario=simple_speaker_listener_v4", "env.num_envs=2",
                          "channel=discrete", "channel.levels=4"), tmp_path / "mpe", seed=0)
    assert metrics["scenario"] == "simple_speaker_listener_v4" and metrics["agents"] == 2
    assert metrics["eval_episodes"] == 2 and math.isfinite(metrics["eval_return"]) and metrics["eval_return"] < 0
    assert metrics["eval_payload_bits_per_message"] > 0
