"""The two-robot grid-navigation env (TorchRL): config, specs, rewards, termination, resets, seeding."""

from __future__ import annotations

import dataclasses
import doctest
import inspect
import warnings
from pathlib import Path

import pytest
import torch
from omegaconf import OmegaConf
from torchrl.envs.utils import check_env_specs, step_mdp

from dcomm.tasks.gridnav.env import GridNavConfig, GridNavEnv

from dcomm.tasks.gridnav.dynamics import ACTIONS, RewardWeights, observe_plain, step_plain

YAML = Path(__file__).resolve().parents[3] / "conf" / "env" / "gridnav.yaml"
STAY, UP, DOWN, LEFT, RIGHT = (ACTIONS[a] for a in ("stay", "up", "down", "left", "right"))


def make_cfg(**over) -> GridNavConfig:
    raw = OmegaConf.to_container(OmegaConf.load(YAML))
    raw.pop("defaults")
    return GridNavConfig(**{**raw, **over})


def make_env(seed: int = 0, **over) -> GridNavEnv:
    return GridNavEnv(seed=seed, **over)


def act(env: GridNavEnv, td, actions) -> dict:
    """Step with ``actions`` (2 ids, broadcast to all envs, or (N, 2)); return the "next" TD."""
    a = torch.as_tensor(actions, dtype=torch.int64).expand(env.batch_size[0], 2).clone()
    td.set(("agents", "action"), a)
    return env.step(td)["next"]


def team_reward(env: GridNavEnv, nxt) -> torch.Tensor:
    r = nxt["agents", "reward"]
    assert r.shape == (env.batch_size[0], 2, 1)
    assert torch.equal(r[:, 0], r[:, 1])  # the team reward goes to both agents
    return r[:, 0, 0]


class SeededPolicy:
    """Uniform random actions from its own generator (independent of torch's global RNG)."""

    def __init__(self, seed: int) -> None:
        self.gen = torch.Generator().manual_seed(seed)

    def __call__(self, td):
        td.set(("agents", "action"), torch.randint(0, 5, (td.batch_size[0], 2), generator=self.gen))
        return td


def test_yaml_defaults_and_config_checks():
    cfg = make_cfg()
    assert (cfg.name, cfg.size, cfg.agents, cfg.max_steps) == ("gridnav", 10, 2, 50)
    assert cfg.weights == RewardWeights(1.0, 0.1, 0.1)
    assert OmegaConf.load(YAML).defaults == ["gridnav_schema", "_self_"]
    with pytest.raises(ValueError, match=r"^env.size must be an integer >= 2, got 1$"):
        dataclasses.replace(cfg, size=1)
    with pytest.raises(ValueError, match="only 2 robots are supported"):
        dataclasses.replace(cfg, agents=3)
    with pytest.raises(ValueError, match=r"^env.max_steps must be an integer >= 1, got 0$"):
        dataclasses.replace(cfg, max_steps=0)
    with pytest.raises(ValueError, match=r"^env.num_envs must be an integer >= 1, got 0$"):
        dataclasses.replace(cfg, num_envs=0)
    with pytest.raises(ValueError, match=r"^env.w_stay must be a finite float >= 0, got -0.5$"):
        dataclasses.replace(cfg, w_stay=-0.5)


def test_keyword_defaults_are_the_yaml_defaults():
    params = inspect.signature(GridNavEnv.__init__).parameters
    assert all(p.kind is p.KEYWORD_ONLY for name, p in params.items() if name != "self")
    yaml = make_cfg()
    for key in ("size", "max_steps", "num_envs", "w_progress", "w_step", "w_stay"):
        assert params[key].default == getattr(yaml, key), key
    assert GridNavEnv(seed=0).cfg == yaml  # the whole config, name and agents included


def test_default_env_with_8_envs_passes_check_env_specs():
    env = GridNavEnv(num_envs=8)
    check_env_specs(env)
    assert env.batch_size == (8,) and env.size == 10 and env.max_steps == 50
    assert env.cfg == dataclasses.replace(make_cfg(), num_envs=8)
    assert env.full_observation_spec["state"].shape == (8, 4, 10, 10)


@pytest.mark.parametrize("bad, message", [
    ({"size": 1}, "env.size must be an integer >= 2, got 1"),
    ({"max_steps": 0}, "env.max_steps must be an integer >= 1, got 0"),
    ({"num_envs": True}, "env.num_envs must be an integer >= 1, got True"),
    ({"size": 4.0}, "env.size must be an integer >= 2, got 4.0"),
    ({"w_stay": -0.5}, "env.w_stay must be a finite float >= 0, got -0.5"),
    ({"w_progress": float("nan")}, "env.w_progress must be a finite float >= 0, got nan"),
])
def test_bad_keyword_raises_the_config_error(bad, message):
    with pytest.raises(ValueError) as exc:
        GridNavEnv(**{"num_envs": 2, **bad})
    assert str(exc.value) == message  # one line, naming the key
    with pytest.raises(ValueError) as exc:  # the same check, the same message, through the config
        dataclasses.replace(make_cfg(), **bad)
    assert str(exc.value) == message


def test_from_config_equals_the_keyword_env():
    cfg = make_cfg(num_envs=5, size=4, max_steps=3, w_stay=0.25)
    env = GridNavEnv.from_config(cfg, seed=3)
    assert env.cfg == cfg and env.batch_size == (5,) and env.device == torch.device("cpu")
    ref = GridNavEnv(num_envs=5, size=4, max_steps=3, w_stay=0.25, seed=3)
    a = env.rollout(12, policy=SeededPolicy(1), break_when_any_done=False)
    b = ref.rollout(12, policy=SeededPolicy(1), break_when_any_done=False)
    assert (a == b).all()
    with pytest.raises(TypeError):
        GridNavEnv(cfg)  # the config goes through from_config, never positionally
    with pytest.raises(TypeError, match="expects a GridNavConfig, got dict"):
        GridNavEnv.from_config(dataclasses.asdict(cfg))


def test_docstring_example_runs():
    """The ``Examples:`` block of the class docstring, run as a doctest."""
    import dcomm.tasks.gridnav.env

    tests = [t for t in doctest.DocTestFinder().find(GridNavEnv, module=dcomm.tasks.gridnav.env, globs={}) if t.examples]
    assert [t.name for t in tests] == ["GridNavEnv"]
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    for t in tests:
        runner.run(t)
    result = runner.summarize(verbose=False)
    assert result.attempted == 4 and result.failed == 0


def test_check_env_specs():
    env = make_env(num_envs=4)
    check_env_specs(env)
    assert env.batch_size == (4,)
    assert env.action_key == ("agents", "action")
    assert env.reward_key == ("agents", "reward")
    assert env.full_action_spec["agents"].shape == (4, 2)
    assert env.full_observation_spec["agents"].shape == (4, 2)
    assert env.full_action_spec["agents", "action"].space.n == 5


def test_rollout_shapes():
    n, g, t = 8, 10, 10
    env = make_env(num_envs=n)
    r = env.rollout(t, break_when_any_done=False)
    assert r.batch_size == (n, t)
    shapes = {
        ("agents", "observation"): ((n, t, 2, 2, g, g), torch.float32),
        ("agents", "action"): ((n, t, 2), torch.int64),
        ("next", "agents", "reward"): ((n, t, 2, 1), torch.float32),
        ("next", "agents", "observation"): ((n, t, 2, 2, g, g), torch.float32),
        ("next", "agents", "done"): ((n, t, 2, 1), torch.bool),
        ("next", "agents", "terminated"): ((n, t, 2, 1), torch.bool),
        ("state",): ((n, t, 4, g, g), torch.float32),
        ("next", "state"): ((n, t, 4, g, g), torch.float32),
        ("oracle_steps",): ((n, t, 1), torch.int64),
        ("step_count",): ((n, t, 1), torch.int64),
        ("next", "done"): ((n, t, 1), torch.bool),
        ("next", "terminated"): ((n, t, 1), torch.bool),
        ("next", "truncated"): ((n, t, 1), torch.bool),
    }
    for key, (shape, dtype) in shapes.items():
        assert r[key].shape == shape, key
        assert r[key].dtype == dtype, key
    # one-hot planes: exactly one cell per plane
    assert torch.equal(r["agents", "observation"].sum((-1, -2)), torch.ones(n, t, 2, 2))
    assert torch.equal(r["state"].sum((-1, -2)), torch.ones(n, t, 4))
    assert torch.equal(r["step_count"][:, :, 0], torch.arange(t).expand(n, t))
    assert ((r["agents", "action"] >= 0) & (r["agents", "action"] < 5)).all()


def test_walls_block():
    env = make_env(num_envs=1)
    g = env.size
    goal = [[g - 1, g - 1], [g - 1, g - 1]]
    for loc, a in (([3, 0], LEFT), ([0, 3], UP), ([g - 1, 3], DOWN), ([3, g - 1], RIGHT)):
        td = env.set_state(torch.tensor([loc, [5, 5]]), torch.tensor(goal))
        act(env, td, [a, STAY])
        assert env.loc[0, 0].tolist() == loc
    td = env.set_state(torch.tensor([[0, 0], [5, 5]]), torch.tensor(goal))
    act(env, td, [RIGHT, UP])
    assert env.loc[0].tolist() == [[0, 1], [4, 5]]
    # robots may share a cell
    td = env.set_state(torch.tensor([[2, 2], [2, 4]]), torch.tensor(goal))
    act(env, td, [RIGHT, LEFT])
    assert env.loc[0].tolist() == [[2, 3], [2, 3]]


def test_goal_reach_terminates_with_exact_reward():
    env = make_env(num_envs=3)
    td = env.set_state(torch.tensor([[2, 3], [5, 5]]), torch.tensor([[2, 4], [4, 5]]))
    nxt = act(env, td, [RIGHT, UP])
    assert nxt["terminated"].all() and nxt["done"].all() and not nxt["truncated"].any()
    assert nxt["agents", "terminated"].all() and nxt["agents", "done"].all()
    # each robot: w_progress * 1, no step penalty (at goal after), no stay penalty
    assert torch.equal(team_reward(env, nxt), torch.full((3,), 2.0))
    # only one robot reaching its goal does not terminate
    td = env.set_state(torch.tensor([[2, 3], [5, 5]]), torch.tensor([[2, 4], [3, 5]]))
    nxt = act(env, td, [RIGHT, UP])
    assert not nxt["done"].any() and not nxt["agents", "done"].any()
    torch.testing.assert_close(team_reward(env, nxt), torch.full((3,), 1.0 + 1.0 - 0.1), rtol=0, atol=1e-6)


@pytest.mark.parametrize("w", [(1.0, 0.1, 0.1), (0.5, 0.25, 0.125)])
def test_reward_arithmetic_stay_and_step_penalty(w):
    wp, ws, wst = w
    env = make_env(num_envs=2, w_progress=wp, w_step=ws, w_stay=wst)
    loc = torch.tensor([[4, 4], [6, 6]])
    goal = torch.tensor([[0, 0], [6, 6]])  # robot 1 starts on its goal
    cases = [
        ([STAY, STAY], (-ws - wst) + 0.0),  # stay away from goal; stay on goal is free
        ([UP, STAY], (wp - ws) + 0.0),  # progress; robot 1 stays at goal
        ([DOWN, STAY], (-wp - ws) + 0.0),  # moving away loses progress
        ([STAY, LEFT], (-ws - wst) + (-wp - ws)),  # robot 1 leaves its goal
        ([LEFT, UP], (wp - ws) + (-wp - ws)),
    ]
    for actions, expected in cases:
        td = env.set_state(loc, goal)
        nxt = act(env, td, actions)
        got = team_reward(env, nxt)
        exp = torch.full((2,), expected, dtype=torch.float32)
        if w[1:] == (0.25, 0.125):  # dyadic weights: exact in float32
            assert torch.equal(got, exp), (actions, got, expected)
        else:
            torch.testing.assert_close(got, exp, rtol=0, atol=1e-6)
    # step_plain on raw tensors gives the same per-robot rewards
    new_loc, r, at_goal = step_plain(loc, goal, torch.tensor([STAY, LEFT]), RewardWeights(*w), size=env.size)
    assert new_loc.tolist() == [[4, 4], [6, 5]] and at_goal.tolist() == [False, False]
    torch.testing.assert_close(r, torch.tensor([-ws - wst, -wp - ws]), rtol=0, atol=1e-6)


def test_truncation_at_max_steps():
    env = make_env(num_envs=4, max_steps=3)
    td = env.set_state(torch.tensor([[0, 0], [9, 9]]), torch.tensor([[5, 5], [1, 1]]))
    r = env.rollout(
        10, policy=lambda td: td.set(("agents", "action"), torch.zeros(4, 2, dtype=torch.int64)),
        tensordict=td, auto_reset=False, break_when_any_done=True,
    )
    assert r.batch_size == (4, 3)
    assert r["next", "truncated"][:, :, 0].tolist() == [[False, False, True]] * 4
    assert r["next", "done"][:, :, 0].tolist() == [[False, False, True]] * 4
    assert not r["next", "terminated"].any()
    assert r["next", "agents", "done"][:, -1].all() and r["next", "agents", "truncated"][:, -1].all()
    assert r["next", "step_count"][:, :, 0].tolist() == [[1, 2, 3]] * 4
    torch.testing.assert_close(r["next", "agents", "reward"], torch.full((4, 3, 2, 1), 2 * (-0.1 - 0.1)))


def test_auto_reset_rollout_on_small_grid():
    """Episodes end and restart inside a rollout (partial resets through step_and_maybe_reset)."""
    env = make_env(num_envs=16, size=2, max_steps=3)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        r = env.rollout(30, policy=SeededPolicy(0), break_when_any_done=False)
    done = r["next", "done"][:, :-1, 0]
    assert done.any() and r["next", "terminated"].any() and r["next", "truncated"].any()
    assert r["next", "step_count"].max() == 3
    # after a done step the next root step_count is 0, otherwise the count carries on
    sc, nsc = r["step_count"][:, 1:, 0], r["next", "step_count"][:, :-1, 0]
    assert (sc[done] == 0).all() and torch.equal(sc[~done], nsc[~done])
    # oracle_steps is fixed within an episode (partial resets leave the other envs' value alone)
    osteps = r["oracle_steps"][..., 0]
    assert torch.equal(osteps, r["next", "oracle_steps"][..., 0])
    assert torch.equal(osteps[:, 1:][~done], osteps[:, :-1][~done])
    same = (r["agents", "observation"][:, 1:] == r["next", "agents", "observation"][:, :-1]).flatten(2).all(-1)
    assert same[~done].all()
    # replay every transition with the plain dynamics, from cells decoded off the one-hot planes
    g = env.size

    def cells(planes):
        idx = planes.flatten(-2).argmax(-1)
        return torch.stack((idx // g, idx % g), -1)

    obs, nxt = r["agents", "observation"], r["next", "agents", "observation"]
    assert (obs.flatten(-2).sum(-1) == 1).all()
    loc, goal = cells(obs[..., 0, :, :]), cells(obs[..., 1, :, :]).flip(-2)  # robot i sees goal of 1 - i
    expect, reward, _ = step_plain(loc, goal, r["agents", "action"], env.weights, size=g)
    assert torch.equal(cells(nxt[..., 0, :, :]), expect)
    # the critic's state and the next planes agree with those cells in every stored step (no
    # buffer the env reuses for partial resets leaks into the rollout)
    assert torch.equal(r["state"], observe_plain(loc, goal, size=g)[1])
    nloc, ngoal = cells(nxt[..., 0, :, :]), cells(nxt[..., 1, :, :]).flip(-2)
    assert torch.equal(r["next", "state"], observe_plain(nloc, ngoal, size=g)[1])
    assert torch.equal(ngoal, goal)
    assert torch.allclose(r["next", "agents", "reward"][..., 0, 0], reward.sum(-1))


def test_partial_reset_only_changes_masked_envs():
    env = make_env(num_envs=4)
    td = env.reset()
    for _ in range(2):
        td = step_mdp(env.step(SeededPolicy(1)(td)))
    loc, goal, oracle = env.loc.clone(), env.goal.clone(), env.oracle_steps.clone()
    obs = td["agents", "observation"].clone()
    mask = torch.tensor([True, False, True, False])
    td.set("_reset", mask.unsqueeze(-1))
    out = env.reset(td)
    keep = ~mask
    assert torch.equal(env.loc[keep], loc[keep]) and torch.equal(env.goal[keep], goal[keep])
    assert torch.equal(env.oracle_steps[keep], oracle[keep])
    assert torch.equal(out["agents", "observation"][keep], obs[keep])
    assert out["step_count"][:, 0].tolist() == [0, 2, 0, 2]
    changed = (env.loc[mask] != loc[mask]).flatten(1).any(-1) | (env.goal[mask] != goal[mask]).flatten(1).any(-1)
    assert changed.all()
    fresh_obs, fresh_state = observe_plain(env.loc, env.goal, size=env.size)
    assert torch.equal(out["agents", "observation"], fresh_obs) and torch.equal(out["state"], fresh_state)
    # a second partial reset (the env reuses its reset buffers) leaves the first result intact
    first = out.select(("agents", "observation"), "state").clone()
    again = step_mdp(env.step(SeededPolicy(2)(out.exclude("_reset"))))
    again.set("_reset", torch.tensor([[False], [True], [False], [False]]))
    again = env.reset(again)
    assert (out.select(*first.keys(True, True)) == first).all()
    assert torch.equal(again["state"], observe_plain(env.loc, env.goal, size=env.size)[1])
    # a per-agent reset flag resets its whole env, and every env's planes stay exact
    td = again.exclude("_reset")
    agent_reset = torch.zeros(4, 2, 1, dtype=torch.bool)
    agent_reset[0, 1] = True
    td.set(("agents", "_reset"), agent_reset)
    loc = env.loc.clone()
    out = env.reset(td)
    assert torch.equal(env.loc[1:], loc[1:]) and not torch.equal(env.loc[0], loc[0])
    fresh_obs, fresh_state = observe_plain(env.loc, env.goal, size=env.size)
    assert torch.equal(out["agents", "observation"], fresh_obs) and torch.equal(out["state"], fresh_state)


def test_seeding_reproducible():
    def run(seed: int):
        env = make_env(seed=seed, num_envs=4, max_steps=5)
        return env.rollout(12, policy=SeededPolicy(7), break_when_any_done=False)

    a, b, c = run(3), run(3), run(4)
    assert (a == b).all()
    assert not torch.equal(a["state"], c["state"])
    env = make_env(seed=0, num_envs=4)
    first = env.reset()["state"]
    env.set_seed(0)
    assert torch.equal(env.reset()["state"], first)


def test_observation_own_location_and_other_goal():
    env = make_env(num_envs=2)
    g = env.size
    loc, goal = torch.tensor([[1, 2], [3, 4]]), torch.tensor([[5, 6], [7, 8]])
    td = env.set_state(loc, goal)

    def plane(cell):
        p = torch.zeros(g, g)
        p[cell[0], cell[1]] = 1.0
        return p

    obs, state = td["agents", "observation"], td["state"]
    for n in range(2):
        assert torch.equal(obs[n, 0, 0], plane(loc[0])) and torch.equal(obs[n, 0, 1], plane(goal[1]))
        assert torch.equal(obs[n, 1, 0], plane(loc[1])) and torch.equal(obs[n, 1, 1], plane(goal[0]))
        assert not torch.equal(obs[n, 0, 1], plane(goal[0]))  # never its own goal
        assert torch.equal(state[n], torch.stack([plane(loc[0]), plane(loc[1]), plane(goal[0]), plane(goal[1])]))
    nxt = act(env, td, [DOWN, RIGHT])
    assert torch.equal(nxt["agents", "observation"][0, 0, 0], plane([2, 2]))
    assert torch.equal(nxt["agents", "observation"][0, 1, 0], plane([3, 5]))
    assert torch.equal(nxt["agents", "observation"][0, 0, 1], plane(goal[1]))


def test_oracle_steps_is_max_manhattan():
    env = make_env(num_envs=64)
    td = env.reset()
    d = (env.loc - env.goal).abs().sum(-1)  # (N, 2), starts right after reset
    assert torch.equal(td["oracle_steps"][:, 0], d.max(-1).values)
    td = env.set_state(torch.tensor([[0, 0], [9, 9]]), torch.tensor([[2, 3], [9, 8]]))
    assert (td["oracle_steps"] == 5).all()
    nxt = act(env, td, [RIGHT, STAY])
    assert (nxt["oracle_steps"] == 5).all()  # fixed for the episode
