"""Two-robot grid navigation with hidden goals, as a batched multi-agent TorchRL environment.

Each of two robots must reach its own goal cell on a ``G x G`` grid, but a robot never sees its
own goal: it sees its own location and the *other* robot's goal, so the team only does well if
the robots tell each other where to go. The dynamics live in the plain-torch functions
:func:`step_plain` and :func:`observe_plain`; :class:`GridNavEnv` wraps them in TorchRL's
:class:`~torchrl.envs.EnvBase` (``batch_size [N]``, one group ``"agents"`` of 2 agents).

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

import math
from dataclasses import dataclass
from typing import Final, Literal, NamedTuple

import torch
from tensordict import TensorDict, TensorDictBase
from torch import Tensor
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

ActionName = Literal["stay", "up", "down", "left", "right"]
ACTIONS: Final[dict[ActionName, int]] = {"stay": 0, "up": 1, "down": 2, "left": 3, "right": 4}
NUM_ACTIONS: Final = 5
NUM_AGENTS: Final = 2
GROUP: Final = "agents"

# (row, col) displacement of each action, indexed by action id.
_DELTAS: Final = ((0, 0), (-1, 0), (1, 0), (0, -1), (0, 1))


@dataclass
class GridNavConfig:
    """Schema of ``conf/env/gridnav.yaml`` (defaults live in the YAML)."""

    name: str
    size: int
    agents: int
    max_steps: int
    num_envs: int
    w_progress: float
    w_step: float
    w_stay: float

    def __post_init__(self) -> None:
        for key, low in (("size", 2), ("max_steps", 1), ("num_envs", 1)):
            value = getattr(self, key)
            if isinstance(value, bool) or not isinstance(value, int) or value < low:
                raise ValueError(f"env.{key} must be an integer >= {low}, got {value}")
        if self.agents != NUM_AGENTS:
            raise ValueError(f"env.agents must be 2 (only 2 robots are supported), got {self.agents}")
        for key in ("w_progress", "w_step", "w_stay"):
            value = getattr(self, key)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not (
                math.isfinite(value) and value >= 0
            ):
                raise ValueError(f"env.{key} must be a finite float >= 0, got {value}")

    @property
    def weights(self) -> RewardWeights:
        return RewardWeights(float(self.w_progress), float(self.w_step), float(self.w_stay))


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
    # One scatter into zeros per output (3x faster than one_hot + float + stack + flip at N=1024).
    obs_idx = torch.stack((cell_loc, cell_goal.flip(-1)), dim=-1)  # (..., robot, [own loc|other goal])
    obs = loc.new_zeros(*lead, 2, 2, g2, dtype=torch.float32).scatter_(-1, obs_idx.unsqueeze(-1), 1.0)
    state_idx = torch.cat((cell_loc, cell_goal), dim=-1)  # (..., 4): loc_0, loc_1, goal_0, goal_1
    state = loc.new_zeros(*lead, 4, g2, dtype=torch.float32).scatter_(-1, state_idx.unsqueeze(-1), 1.0)
    return obs.view(*lead, 2, 2, size, size), state.view(*lead, 4, size, size)


def manhattan(a: Tensor, b: Tensor) -> Tensor:
    """``(..., 2)`` cells -> ``(...)`` int64 Manhattan distances."""
    return (a - b).abs().sum(-1)


class GridNavEnv(EnvBase):
    """``N`` independent two-robot grid-navigation episodes in one batched TorchRL env.

    Keys (``N = cfg.num_envs``, ``G = cfg.size``; the group ``"agents"`` has batch size ``(N, 2)``):

    * observations: ``("agents", "observation")`` ``(N, 2, 2, G, G)`` float32 (see
      :func:`observe_plain`); ``"state"`` ``(N, 4, G, G)`` float32, the critic's full state;
      ``"oracle_steps"`` ``(N, 1)`` int64, the max over robots of the start-to-goal Manhattan
      distance (a lower bound on the episode length, fixed for the episode);
      ``"step_count"`` ``(N, 1)`` int64, steps taken in the current episode.
    * action: ``("agents", "action")`` ``(N, 2)`` int64, ``Categorical(5)``.
    * reward: ``("agents", "reward")`` ``(N, 2, 1)`` float32, the team reward (same for both agents).
    * done: ``"done"``, ``"terminated"``, ``"truncated"`` ``(N, 1)`` bool, and the same three under
      ``"agents"`` as ``(N, 2, 1)`` (broadcast over agents, for per-agent value targets).
      ``terminated``: both robots at their goals after the step; ``truncated``: ``step_count``
      reached ``max_steps`` without termination (the two are exclusive); ``done`` = either.

    Start and goal cells are drawn uniformly and independently per robot at every (partial) reset;
    a goal may coincide with its start. Done flags are always False right after a reset (even if
    both robots start on their goals: that episode terminates after its first step unless a robot
    leaves its goal). Randomness comes from a CPU :class:`torch.Generator` owned by the env
    (:meth:`set_seed`), so a seed gives the same episodes on every device. The env is stateful: the
    cells live in the buffers ``loc``, ``goal`` ``(N, 2, 2)``; :meth:`set_state` places robots and
    goals explicitly (tests, evaluation). ``"step_count"`` clashes with TorchRL's ``StepCounter``
    transform: do not add one.
    """

    def __init__(self, cfg: GridNavConfig, *, device: torch.device | str = "cpu", seed: int | None = None) -> None:
        super().__init__(device=device, batch_size=torch.Size([cfg.num_envs]))
        self.cfg = cfg
        self.size = cfg.size
        self.max_steps = cfg.max_steps
        self.weights = cfg.weights
        self._rng = torch.Generator(device="cpu")
        n, g, dev = cfg.num_envs, cfg.size, self.device
        self.register_buffer("loc", torch.zeros(n, NUM_AGENTS, 2, dtype=torch.int64, device=dev))
        self.register_buffer("goal", torch.zeros(n, NUM_AGENTS, 2, dtype=torch.int64, device=dev))
        self.register_buffer("step_count", torch.zeros(n, 1, dtype=torch.int64, device=dev))
        self.register_buffer("oracle_steps", torch.zeros(n, 1, dtype=torch.int64, device=dev))
        # Output planes of partial resets (see _reset): rows outside the reset mask are stale.
        self._reset_obs = torch.zeros(n, NUM_AGENTS, 2, g, g, device=dev)
        self._reset_state = torch.zeros(n, 4, g, g, device=dev)
        self._make_specs(n, g)
        self.set_seed(seed)

    def _make_specs(self, n: int, g: int) -> None:
        dev, group = self.device, (n, NUM_AGENTS)
        self.full_observation_spec = Composite(
            {
                GROUP: Composite(
                    observation=Bounded(0.0, 1.0, shape=(*group, 2, g, g), dtype=torch.float32, device=dev),
                    shape=group, device=dev,
                ),
                "state": Bounded(0.0, 1.0, shape=(n, 4, g, g), dtype=torch.float32, device=dev),
                "oracle_steps": Bounded(0, 2 * (g - 1), shape=(n, 1), dtype=torch.int64, device=dev),
                "step_count": Unbounded(shape=(n, 1), dtype=torch.int64, device=dev),
            },
            shape=(n,), device=dev,
        )
        self.full_action_spec = Composite(
            {GROUP: Composite(action=Categorical(NUM_ACTIONS, shape=group, dtype=torch.int64, device=dev),
                              shape=group, device=dev)},
            shape=(n,), device=dev,
        )
        self.full_reward_spec = Composite(
            {GROUP: Composite(reward=Unbounded(shape=(*group, 1), dtype=torch.float32, device=dev),
                              shape=group, device=dev)},
            shape=(n,), device=dev,
        )

        def flags(shape: tuple[int, ...]) -> dict[str, Categorical]:
            return {k: Categorical(2, shape=(*shape, 1), dtype=torch.bool, device=dev)
                    for k in ("done", "terminated", "truncated")}

        self.full_done_spec = Composite(
            {GROUP: Composite(flags(group), shape=group, device=dev), **flags((n,))},
            shape=(n,), device=dev,
        )

    # -- TorchRL hooks -------------------------------------------------------------------------

    def _set_seed(self, seed: int | None) -> None:
        if seed is None:
            self._rng.seed()
        else:
            self._rng.manual_seed(seed)

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        """Redraw starts and goals of the envs in the ``"_reset"`` mask (all envs when absent).

        Reads ``"_reset"`` ``(N, 1)`` and/or ``("agents", "_reset")`` ``(N, 2, 1)`` (any agent
        flag resets its whole env). Fresh cells are drawn for all ``N`` envs and kept only where
        masked, so the generator advances by the same amount whatever the mask.

        A partial reset flagged by the root ``"_reset"`` (as ``step_and_maybe_reset`` and the
        collectors flag it) only computes the planes of the masked envs and writes them into
        reused buffers: outside the mask its output holds stale planes, as TorchRL's stateless
        envs hold fresh random states there, because :meth:`reset` keeps the input's values
        outside that mask (``_update_during_reset`` copies out of the buffers). This skips a
        full-size clone per reset: 1.3x more steps/s at N=1024. Flagged by the agents' flags
        alone, TorchRL takes the whole output, so the planes of every env are recomputed.
        """
        mask = self._reset_mask(tensordict)
        n, g = self.batch_size[0], self.size
        cells = torch.randint(0, g, (2, n, NUM_AGENTS, 2), generator=self._rng).to(self.device)
        oracle = manhattan(cells[0], cells[1]).amax(-1, keepdim=True)  # (N, 1)
        false = torch.zeros(n, 1, dtype=torch.bool, device=self.device)
        if mask is None or bool(mask.all()):
            self.loc.copy_(cells[0])
            self.goal.copy_(cells[1])
            self.oracle_steps.copy_(oracle)
            self.step_count.zero_()
            return self._output(false, false)
        idx = mask.nonzero().squeeze(-1)
        self.loc[idx] = cells[0][idx]
        self.goal[idx] = cells[1][idx]
        self.oracle_steps[idx] = oracle[idx]
        self.step_count[idx] = 0
        if tensordict.get("_reset", None) is None:
            return self._output(false, false)
        obs, state = self._reset_obs, self._reset_state
        obs[idx], state[idx] = observe_plain(self.loc[idx], self.goal[idx], size=self.size)
        return self._output(false, false, obs=obs, state=state)

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        action = tensordict.get((GROUP, "action")).to(torch.int64)
        new_loc, reward, at_goal = step_plain(self.loc, self.goal, action, self.weights, size=self.size)
        self.loc.copy_(new_loc)
        self.step_count.add_(1)
        terminated = at_goal.all(-1, keepdim=True)
        truncated = (self.step_count >= self.max_steps) & ~terminated
        team = reward.sum(-1, keepdim=True)  # (N, 1)
        return self._output(terminated, truncated, team)

    # -- helpers -------------------------------------------------------------------------------

    def _reset_mask(self, tensordict: TensorDictBase | None) -> Tensor | None:
        """``(N,)`` bool mask of envs to reset, or None for all."""
        if tensordict is None:
            return None
        n = self.batch_size[0]
        mask = None
        for key in ("_reset", (GROUP, "_reset")):
            value = tensordict.get(key, None)
            if value is not None:
                value = value.reshape(n, -1).any(-1)
                mask = value if mask is None else mask | value
        return mask

    def _output(self, terminated: Tensor, truncated: Tensor, team_reward: Tensor | None = None, *,
                obs: Tensor | None = None, state: Tensor | None = None) -> TensorDict:
        """Assemble the output TensorDict from the current buffers; flags ``(N, 1)`` bool.
        ``obs``/``state``: the planes of the current cells when the caller has them already."""
        n = self.batch_size[0]
        if obs is None or state is None:
            obs, state = observe_plain(self.loc, self.goal, size=self.size)
        done = terminated | truncated

        def per_agent(x: Tensor) -> Tensor:
            return x.unsqueeze(1).expand(n, NUM_AGENTS, 1).clone()

        agents = {"observation": obs, "done": per_agent(done), "terminated": per_agent(terminated),
                  "truncated": per_agent(truncated)}
        if team_reward is not None:
            agents["reward"] = per_agent(team_reward)
        # Every leaf is built here with its batch dims and on the env's device, so skip the
        # constructor's checks, as TorchRL's own GymLikeEnv does (measured: 112 -> 55 us a step
        # at N=1024); check_env_specs in the tests guards the shapes.
        return TensorDict._new_unsafe(
            {
                GROUP: TensorDict._new_unsafe(agents, batch_size=torch.Size((n, NUM_AGENTS)), device=self.device),
                "state": state,
                "oracle_steps": self.oracle_steps.clone(),
                "step_count": self.step_count.clone(),
                "done": done,
                "terminated": terminated,
                "truncated": truncated,
            },
            batch_size=torch.Size((n,)),
            device=self.device,
        )

    def set_state(self, loc: Tensor, goal: Tensor) -> TensorDict:  # type: ignore[override]
        """Place robots and goals explicitly and start a new episode in every env.

        Args:
            loc: ``(N, 2, 2)`` or ``(2, 2)`` (broadcast to all envs) int cells ``(row, col)`` of
                robots 0 and 1; they become the episode's starts (``oracle_steps`` is computed
                from them) and ``step_count`` is set to 0.
            goal: same shape, the goals of robots 0 and 1.

        Returns:
            the reset-like TensorDict of the new state (done flags False); write
            ``("agents", "action")`` into it and pass it to :meth:`step`.
        """
        n, g = self.batch_size[0], self.size
        loc = torch.as_tensor(loc, dtype=torch.int64, device=self.device).expand(n, NUM_AGENTS, 2)
        goal = torch.as_tensor(goal, dtype=torch.int64, device=self.device).expand(n, NUM_AGENTS, 2)
        for name, cells in (("loc", loc), ("goal", goal)):
            if bool(((cells < 0) | (cells >= g)).any()):
                raise ValueError(f"set_state: {name} cells must lie in [0, {g}), got {cells.tolist()}")
        self.loc.copy_(loc)
        self.goal.copy_(goal)
        self.step_count.zero_()
        self.oracle_steps.copy_(manhattan(self.loc, self.goal).amax(-1, keepdim=True))
        false = torch.zeros(n, 1, dtype=torch.bool, device=self.device)
        return self._output(false, false)
