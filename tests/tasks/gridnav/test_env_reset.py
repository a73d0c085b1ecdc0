"""GridNavEnv's auto-reset path: its ``maybe_reset`` and its no-op ``_complete_done`` give exactly
what TorchRL's own versions give."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDictBase
from torchrl.envs import EnvBase
from torchrl.envs.utils import step_mdp

from dcomm.tasks.gridnav.env import GridNavEnv

from dcomm.tasks.gridnav.dynamics import observe_plain


def make_env(seed: int = 0, n: int = 16) -> GridNavEnv:
    # a 3x3 grid with 4-step episodes: partial and full resets every few steps
    return GridNavEnv(size=3, max_steps=4, num_envs=n, seed=seed)


def assert_same(a: TensorDictBase, b: TensorDictBase) -> None:
    keys = set(a.keys(True, True))
    assert keys == set(b.keys(True, True))
    for k in keys:
        assert a.get(k).dtype == b.get(k).dtype and torch.equal(a.get(k), b.get(k)), k


@pytest.mark.parametrize("n", [16, 1])
def test_maybe_reset_equals_torchrl_default_leaf_for_leaf(n):
    """Same seeds and actions: the override and EnvBase.maybe_reset agree on every leaf, whether the
    input holds the planes the step returned (fresh path) or copies of them (copy path), and for
    full resets (n=1); the stored step output, whose tensors the input shares, keeps its terminal
    observations."""
    ours, ref = make_env(n=n), make_env(n=n)
    td_ours, td_ref = ours.reset(), ref.reset()
    gen = torch.Generator().manual_seed(3)
    counts: dict[str, int] = {}
    for t in range(60):
        action = torch.randint(0, 5, (n, 2), generator=gen)
        extra = torch.rand(n, 3, generator=gen)  # a foreign leaf, as a policy output
        for td in (td_ours, td_ref):
            td.set(("agents", "action"), action.clone())
            td.set("extra", extra.clone())
        out_ours, out_ref = ours.step(td_ours), ref.step(td_ref)
        nxt_ours, nxt_ref = step_mdp(out_ours), step_mdp(out_ref)
        if t % 2:  # copy path: the input's planes are not the very tensors the step returned
            nxt_ours = nxt_ours.clone()
        stored = out_ours["next"].clone()
        done = nxt_ours["done"]
        kind = "full" if done.all() else "partial" if done.any() else "none"
        counts[kind] = counts.get(kind, 0) + 1
        td_ours, td_ref = ours.maybe_reset(nxt_ours), EnvBase.maybe_reset(ref, nxt_ref)
        assert_same(td_ours, td_ref)
        assert_same(out_ours["next"], stored)  # the rollout's "next" data is never written in place
        assert not td_ours["done"].any() and "_reset" not in td_ours.keys()
        fresh_obs, fresh_state = observe_plain(ours.loc, ours.goal, size=ours.size)
        assert torch.equal(td_ours["agents", "observation"], fresh_obs) and torch.equal(td_ours["state"], fresh_state)
    assert torch.equal(ours.loc, ref.loc) and torch.equal(ours.goal, ref.goal)
    assert counts.get("partial" if n > 1 else "full", 0) >= 10 and counts.get("none", 0) >= 1, counts


def test_maybe_reset_keeps_planes_it_did_not_return_outside_the_reset_rows():
    """Input planes that are not the ones the last step returned (here: edited, after set_state)
    are kept outside the reset rows, as EnvBase.maybe_reset keeps them."""
    env, ref = make_env(n=4), make_env(n=4)
    loc = torch.tensor([[[0, 0], [2, 2]]] * 4)
    tds = []
    for e in (env, ref):
        e.reset()
        td = e.set_state(loc, loc.flip(-2))
        td.set("done", torch.tensor([[True], [False], [False], [False]]))
        td.set(("agents", "observation"), td["agents", "observation"].clone().index_fill_(0, torch.tensor([2]), 0.5))
        tds.append(td)
    out, expect = env.maybe_reset(tds[0]), EnvBase.maybe_reset(ref, tds[1])
    assert_same(out, expect)
    assert (out["agents", "observation"][2] == 0.5).all() and not out["done"].any()
    assert torch.equal(out["agents", "observation"][0], observe_plain(env.loc, env.goal, size=env.size)[0][0])


def test_complete_done_is_a_no_op_because_outputs_are_complete():
    """TorchRL's EnvBase._complete_done would change nothing in any output of this env."""
    env = make_env(n=8)
    outs = [env.reset()]
    td = outs[0]
    for _ in range(6):
        td.set(("agents", "action"), torch.randint(0, 5, (8, 2)))
        out = env.step(td)
        outs.append(out["next"])
        td = env.maybe_reset(step_mdp(out))
    outs.append(env.set_state(torch.zeros(2, 2, dtype=torch.long), torch.ones(2, 2, dtype=torch.long)))
    for data in outs:
        completed = EnvBase._complete_done(env.full_done_spec, data.clone())
        assert_same(completed, data)
