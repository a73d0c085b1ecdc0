"""Plain-torch dynamics of two-robot grid navigation: step, observations, oracle return.

These functions hold the whole task; :class:`~dcomm.tasks.gridnav.env.GridNavEnv` wraps them in TorchRL and
``python -m dcomm.bench.rl`` times them bare, as the baseline of the wrapper's overhead.

Grid conventions: a cell is ``(row, col)``, both in ``[0, G)``; ``row`` grows downwards.
Actions per robot: ``0`` stay, ``1`` up (row - 1), ``2`` down (row + 1), ``3`` left (col - 1),
``4`` right (col + 1). A move off the grid leaves the robot where it is (walls block). Robots
may share a cell (no collisions).

Reward of robot ``i`` for one step (``d_i``: Manhattan distance to its goal)::

    r_i = w_progress * (d_i(before) - d_i(after))
          - w_step  * [robot i not at its goal after the move]
          - w_stay  * [robot i chose stay while not at its goal before the move]

The team reward ``r_0 + r_1`` is given to both agents. A robot at its goal may still move; if it
leaves, it loses ``w_progress`` (and pays ``w_step``) like any step away from its goal, and the
episode only terminates on a step after which *both* robots are at their goals.
"""

from __future__ import annotations

from typing import Final, Literal, NamedTuple

import torch
from torch import Tensor

ActionName = Literal["stay", "up", "down", "left", "right"]
ACTIONS: Final[dict[ActionName, int]] = {"stay": 0, "up": 1, "down": 2, "left": 3, "right": 4}
NUM_ACTIONS: Final = 5
NUM_AGENTS: Final = 2

# (row, col) displacement of each action, indexed by action id.
_DELTAS: Final = ((0, 0), (-1, 0), (1, 0), (0, -1), (0, 1))


class RewardWeights(NamedTuple):
    """The three reward weights of :func:`step_plain` (see the module docstring)."""

    progress: float
    step: float
    stay: float


def step_plain(
    loc: Tensor, goal: Tensor, action: Tensor, weights: RewardWeights | tuple[float, float, float], *, size: int
) -> tuple[Tensor, Tensor, Tensor]:
    """One step of the grid dynamics on raw tensors (no TorchRL); pure, inputs are not modified.

    Args:
        loc: ``(..., R, 2)`` int64 robot cells ``(row, col)`` before the move (``R`` robots).
        goal: ``(..., R, 2)`` int64 goal cells.
        action: ``(..., R)`` int64 action ids in ``[0, 5)``.
        weights: ``(w_progress, w_step, w_stay)``.
        size: grid side ``G``; moves are clamped to ``[0, G)`` (walls block).

    Returns:
        ``new_loc`` ``(..., R, 2)`` int64; ``reward`` ``(..., R)`` float32, each robot's own reward
        (the environment gives the sum over robots to every agent); ``at_goal`` ``(..., R)`` bool,
        whether each robot is at its goal after the move.
    """
    w_progress, w_step, w_stay = weights
    deltas = torch.tensor(_DELTAS, dtype=loc.dtype, device=loc.device)
    new_loc = (loc + deltas[action]).clamp_(0, size - 1)
    dist_before = (loc - goal).abs().sum(-1)
    dist_after = (new_loc - goal).abs().sum(-1)
    at_goal = dist_after == 0
    progress = (dist_before - dist_after).to(torch.float32)
    reward = (
        w_progress * progress
        - w_step * (~at_goal).to(torch.float32)
        - w_stay * ((action == ACTIONS["stay"]) & (dist_before > 0)).to(torch.float32)
    )
    return new_loc, reward, at_goal


def oracle_return(loc: Tensor, goal: Tensor, weights: RewardWeights | tuple[float, float, float]) -> Tensor:
    """Team return ``(...)`` of the shortest paths from ``loc`` to ``goal`` (both ``(..., R, 2)``).

    A robot ``D`` steps away earns ``w_progress`` per step and pays ``w_step`` for the ``D - 1``
    steps that end off its goal; then it stays (free at the goal). This is the most any policy
    can earn, so ``return / oracle_return`` is the fraction of the best return achieved.
    """
    w_progress, w_step, _ = weights
    dist = (loc - goal).abs().sum(-1).to(torch.float32)
    return (w_progress * dist - w_step * (dist - 1).clamp_min(0)).sum(-1)


def observe_plain(loc: Tensor, goal: Tensor, *, size: int) -> tuple[Tensor, Tensor]:
    """One-hot observations of two robots on raw tensors.

    Args:
        loc, goal: ``(..., 2, 2)`` int64 cells ``(row, col)`` of robots 0 and 1 and of their goals.
        size: grid side ``G``.

    Returns:
        ``obs`` ``(..., 2, 2, G, G)`` float32: for robot ``i``, plane 0 is its own location and
        plane 1 the *other* robot's goal (a robot never sees its own goal);
        ``state`` ``(..., 4, G, G)`` float32: planes ``loc_0, loc_1, goal_0, goal_1`` (the critic's
        full state).
    """
    lead, g2 = loc.shape[:-2], size * size
    cell_loc = loc[..., 0] * size + loc[..., 1]  # (..., 2) flat cell index of each robot
    cell_goal = goal[..., 0] * size + goal[..., 1]
    # One scatter into zeros per output: no one_hot, float, stack and flip intermediates.
    obs_idx = torch.stack((cell_loc, cell_goal.flip(-1)), dim=-1)  # (..., robot, [own loc|other goal])
    obs = loc.new_zeros(*lead, 2, 2, g2, dtype=torch.float32).scatter_(-1, obs_idx.unsqueeze(-1), 1.0)
    state_idx = torch.cat((cell_loc, cell_goal), dim=-1)  # (..., 4): loc_0, loc_1, goal_0, goal_1
    state = loc.new_zeros(*lead, 4, g2, dtype=torch.float32).scatter_(-1, state_idx.unsqueeze(-1), 1.0)
    return obs.view(*lead, 2, 2, size, size), state.view(*lead, 4, size, size)


def manhattan(a: Tensor, b: Tensor) -> Tensor:
    """``(..., 2)`` cells -> ``(...)`` int64 Manhattan distances."""
    return (a - b).abs().sum(-1)
