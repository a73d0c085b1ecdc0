"""The plain-torch grid dynamics (``dcomm.tasks.gridnav.dynamics``): step, observations, oracle return."""

from __future__ import annotations

import torch

from dcomm.tasks.gridnav.dynamics import ACTIONS, NUM_ACTIONS, RewardWeights, manhattan, observe_plain, oracle_return, step_plain

STAY, UP, DOWN, LEFT, RIGHT = (ACTIONS[a] for a in ("stay", "up", "down", "left", "right"))


def test_oracle_return_equals_the_return_of_shortest_paths_and_bounds_others():
    """Walking straight to the goal (rows first, then stay) earns exactly ``oracle_return``;
    random walks of the same episodes never earn more."""
    g = torch.Generator().manual_seed(3)
    size, n, w = 6, 256, RewardWeights(1.0, 0.1, 0.1)
    loc0 = torch.randint(0, size, (n, 2, 2), generator=g)
    goal = torch.randint(0, size, (n, 2, 2), generator=g)

    def rollout(policy):
        loc, total = loc0.clone(), torch.zeros(n)
        for _ in range(4 * size):
            loc, reward, _ = step_plain(loc, goal, policy(loc), w, size=size)
            total += reward.sum(-1)
        return total

    def straight(loc):
        d = goal - loc
        act = torch.full(loc.shape[:-1], ACTIONS["stay"])
        act = torch.where(d[..., 1] > 0, ACTIONS["right"], act)
        act = torch.where(d[..., 1] < 0, ACTIONS["left"], act)
        act = torch.where(d[..., 0] > 0, ACTIONS["down"], act)
        return torch.where(d[..., 0] < 0, ACTIONS["up"], act)

    best = oracle_return(loc0, goal, w)
    assert torch.allclose(rollout(straight), best)
    rand = rollout(lambda loc: torch.randint(0, 5, loc.shape[:-1], generator=g))
    assert bool((rand <= best + 1e-5).all()) and bool((rand < best - 1e-3).any())


def test_step_plain_moves_blocks_at_walls_and_is_pure():
    loc = torch.tensor([[[0, 0], [2, 2]], [[3, 3], [3, 0]]])
    goal = torch.tensor([[[0, 1], [2, 2]], [[0, 0], [3, 3]]])
    action = torch.tensor([[UP, STAY], [RIGHT, LEFT]])
    before = loc.clone()
    new, reward, at_goal = step_plain(loc, goal, action, (1.0, 0.1, 0.1), size=4)
    assert torch.equal(loc, before)  # inputs are not modified
    assert new.tolist() == [[[0, 0], [2, 2]], [[3, 3], [3, 0]]]  # every move here runs into a wall
    assert at_goal.tolist() == [[False, True], [False, False]]
    # no progress anywhere; robot (0, 1) stays on its goal (free); the others pay the step penalty
    torch.testing.assert_close(reward, torch.tensor([[-0.1, 0.0], [-0.1, -0.1]]))
    assert NUM_ACTIONS == len(ACTIONS) == 5


def test_observe_plain_one_hot_planes():
    loc, goal = torch.tensor([[0, 1], [2, 3]]), torch.tensor([[3, 3], [1, 0]])
    obs, state = observe_plain(loc, goal, size=4)
    assert obs.shape == (2, 2, 4, 4) and state.shape == (4, 4, 4)
    cells = lambda planes: [divmod(int(p.flatten().argmax()), 4) for p in planes]  # noqa: E731
    assert cells(obs[0]) == [(0, 1), (1, 0)]  # robot 0: its own cell, robot 1's goal
    assert cells(obs[1]) == [(2, 3), (3, 3)]  # robot 1: its own cell, robot 0's goal
    assert cells(state) == [(0, 1), (2, 3), (3, 3), (1, 0)]
    assert torch.equal(obs.sum((-1, -2)), torch.ones(2, 2)) and torch.equal(state.sum((-1, -2)), torch.ones(4))
    assert torch.equal(manhattan(loc, goal), torch.tensor([5, 4]))
