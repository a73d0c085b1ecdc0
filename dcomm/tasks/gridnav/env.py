"""Two-robot grid navigation with hidden goals, as a batched multi-agent TorchRL environment.

Each of two robots must reach its own goal cell on a ``G x G`` grid, but a robot never sees its
own goal: it sees its own location and the *other* robot's goal, so the team only does well if
the robots tell each other where to go. The dynamics live in the plain-torch functions of
:mod:`dcomm.tasks.gridnav.dynamics` (its docstring has the grid conventions and the reward);
:class:`GridNavEnv` wraps them in TorchRL's :class:`~torchrl.envs.EnvBase` (``batch_size [N]``,
one group ``"agents"`` of 2 agents).
"""

from __future__ import annotations


import torch
from tensordict import TensorDict, TensorDictBase
from torch import Tensor
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from dcomm.tasks.gridnav.config import GridNavConfig
from dcomm.rl.keys import GROUP
from dcomm.tasks.gridnav.dynamics import NUM_ACTIONS, NUM_AGENTS, manhattan, observe_plain, step_plain



class GridNavEnv(EnvBase):
    """``N`` independent two-robot grid-navigation episodes in one batched TorchRL env.

    Keyword Args:
        size (int): grid side ``G`` (>= 2). Default: ``10``.
        max_steps (int): an episode is truncated after this many steps (>= 1). Default: ``50``.
        num_envs (int): batched episodes ``N``, the env's ``batch_size`` ``[N]`` (>= 1). Default: ``64``.
        w_progress (float): reward per unit decrease of a robot's distance to its goal. Default: ``1.0``.
        w_step (float): cost of a step that ends off the robot's goal. Default: ``0.1``.
        w_stay (float): cost of choosing stay while off the goal. Default: ``0.1``.
        device (torch.device or str): device of the specs and outputs. Default: ``"cpu"``.
        seed (int, optional): seed of the env's generator (:meth:`set_seed`); ``None`` draws a
            fresh one. Default: ``None``.

    The defaults are those of ``conf/env/gridnav.yaml``; the weights are those of
    :func:`~dcomm.tasks.gridnav.dynamics.step_plain` (all finite and >= 0). The values are checked by
    :class:`GridNavConfig` (a bad one raises its ``ValueError``, e.g. ``env.size must be an integer
    >= 2, got 1``) and kept as ``env.cfg``; :meth:`from_config` builds the env of a config.

    Keys (the group ``"agents"`` has batch size ``(N, 2)``):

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

    Examples:
        >>> from dcomm.tasks.gridnav.env import GridNavEnv
        >>> env = GridNavEnv(num_envs=8)
        >>> td = env.rollout(10, break_when_any_done=False)  # done envs start new episodes
        >>> print(td)
        TensorDict(batch_size=[8,10], device=cpu, fields={
            agents: [2]{
                action: i64[],
                done: bool[1],
                observation: f32[2,10,10],
                terminated: bool[1],
                truncated: bool[1]},
            done: bool[1],
            next: {
                agents: [2]{...reward: f32[1],...},
                ...},
            oracle_steps: i64[1],
            state: f32[4,10,10],
            step_count: i64[1],
            terminated: bool[1],
            truncated: bool[1]})
    """

    def __init__(
        self,
        *,
        size: int = 10,
        max_steps: int = 50,
        num_envs: int = 64,
        w_progress: float = 1.0,
        w_step: float = 0.1,
        w_stay: float = 0.1,
        device: torch.device | str = "cpu",
        seed: int | None = None,
    ) -> None:
        # GridNavConfig.__post_init__ is the one validator of these values (Hydra runs it too).
        cfg = GridNavConfig(name="gridnav", size=size, agents=NUM_AGENTS, max_steps=max_steps, num_envs=num_envs,
                            w_progress=w_progress, w_step=w_step, w_stay=w_stay)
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
        # The planes the last step returned, or None after a reset (see maybe_reset). A list, so
        # that updating it on every step skips the slow nn.Module.__setattr__.
        self._stepped: list[tuple[Tensor, Tensor] | None] = [None]
        self._own_leaves = (*self.full_observation_spec.keys(True, True), *self.full_done_spec.keys(True, True))
        self.set_seed(seed)

    @classmethod
    def from_config(cls, cfg: GridNavConfig, *, device: torch.device | str = "cpu",
                    seed: int | None = None) -> GridNavEnv:
        """The env of an ``env`` config (``conf/env/gridnav.yaml``, as Hydra builds it): the keyword
        constructor with the config's values (``cfg.name`` is not used), so ``env.cfg == cfg``."""
        if not isinstance(cfg, GridNavConfig):
            raise TypeError(f"GridNavEnv.from_config expects a GridNavConfig, got {type(cfg).__name__}")
        return cls(size=cfg.size, max_steps=cfg.max_steps, num_envs=cfg.num_envs, w_progress=cfg.w_progress,
                   w_step=cfg.w_step, w_stay=cfg.w_stay, device=device, seed=seed)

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

    def reference_return(self) -> Tensor:
        """The return of shortest paths from the current starts, per env slot (execution scores a
        team's return against it)."""
        from dcomm.tasks.gridnav.dynamics import oracle_return

        return oracle_return(self.loc, self.goal, self.weights)

    def _set_seed(self, seed: int | None) -> None:
        if seed is None:
            self._rng.seed()
        else:
            self._rng.manual_seed(seed)

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        """Redraw starts and goals of the envs in the ``"_reset"`` mask (all envs when absent).

        Reads ``"_reset"`` ``(N, 1)`` and/or ``("agents", "_reset")`` ``(N, 2, 1)`` (any agent
        flag resets its whole env).

        A partial reset flagged by the root ``"_reset"`` only computes the planes of the masked
        envs and writes them into reused buffers: outside the mask its output holds stale planes,
        as TorchRL's stateless envs hold fresh random states there, because :meth:`reset` keeps the
        input's values outside that mask. Flagged by the agents' flags alone, TorchRL takes the
        whole output, so the planes of every env are recomputed. (Partial auto-resets during
        rollouts and collection skip this method, see :meth:`maybe_reset`; full ones come here.)
        """
        self._stepped[0] = None
        mask = self._reset_mask(tensordict)
        n = self.batch_size[0]
        false = torch.zeros(n, 1, dtype=torch.bool, device=self.device)
        if mask is None or bool(mask.all()):
            self._redraw(None)
            return self._output(false, false)
        idx = self._redraw(mask)
        if tensordict.get("_reset", None) is None:
            return self._output(false, false)
        obs, state = self._reset_obs, self._reset_state
        obs[idx], state[idx] = observe_plain(self.loc[idx], self.goal[idx], size=self.size)
        return self._output(false, false, obs=obs, state=state)

    def maybe_reset(self, tensordict: TensorDictBase) -> TensorDictBase:
        """Start new episodes in the envs flagged ``"done"`` in ``tensordict`` (a ``step_mdp`` output).

        The result equals :meth:`EnvBase.maybe_reset`'s, leaf for leaf (tested): in the done envs
        the env's own leaves start a new episode (done flags False) and every other leaf (actions,
        policy outputs) is zeroed, as TorchRL pads; the other envs keep the input's values.

        TorchRL merges each leaf of the reset output with a ``torch.where`` over all ``N`` envs.
        Here, when the input's planes are the very tensors the env's last step returned (as in
        ``step_and_maybe_reset``, rollouts and collectors), the planes of the current cells are
        computed afresh, which is the same and cheaper; other inputs get copies of their planes with
        the done rows overwritten. The input's tensors are never written in place: they may be the
        rollout's ``"next"`` data. Inputs this method does not know (a missing env key, a
        non-tensor leaf) and full resets go to TorchRL's version.
        """
        done = tensordict.get("done", None)
        if done is None or not bool(done.any()):
            return tensordict
        mask = done.reshape(-1)
        leaves = dict(tensordict.items(include_nested=True, leaves_only=True))
        if bool(mask.all()) or not all(isinstance(v, Tensor) for v in leaves.values()) or any(
                key not in leaves for key in self._own_leaves):
            return super().maybe_reset(tensordict)
        stepped, self._stepped[0] = self._stepped[0], None
        fresh_planes = stepped is not None and (
            leaves[(GROUP, "observation")] is stepped[0] and leaves["state"] is stepped[1])
        idx = self._redraw(mask)
        if fresh_planes:
            obs, state = observe_plain(self.loc, self.goal, size=self.size)
            fresh = {(GROUP, "observation"): obs, "state": state}
        else:
            obs, state = observe_plain(self.loc[idx], self.goal[idx], size=self.size)
            fresh = {(GROUP, "observation"): leaves[(GROUP, "observation")].index_put((idx,), obs),
                     "state": leaves["state"].index_put((idx,), state)}
        fresh["oracle_steps"] = leaves["oracle_steps"].index_put((idx,), self.oracle_steps[idx])
        fresh["step_count"] = leaves["step_count"].index_put((idx,), self.step_count[idx])
        for key, value in leaves.items():
            if key not in fresh:  # done flags (False after a reset) and every foreign leaf: zero padding
                fresh[key] = value.masked_fill(mask.view(-1, *(1,) * (value.ndim - 1)), 0)
        for key, value in fresh.items():  # every value has the input leaf's shape, dtype and device
            tensordict._set_tuple(key if isinstance(key, tuple) else (key,), value, inplace=False,
                                  validated=True, non_blocking=False)
        return tensordict

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        action = tensordict.get((GROUP, "action")).to(torch.int64)
        new_loc, reward, at_goal = step_plain(self.loc, self.goal, action, self.weights, size=self.size)
        self.loc.copy_(new_loc)
        self.step_count.add_(1)
        terminated = at_goal.all(-1, keepdim=True)
        truncated = (self.step_count >= self.max_steps) & ~terminated
        team = reward.sum(-1, keepdim=True)  # (N, 1)
        obs, state = observe_plain(new_loc, self.goal, size=self.size)
        self._stepped[0] = (obs, state)  # see maybe_reset
        return self._output(terminated, truncated, team, obs=obs, state=state)

    @classmethod
    def _complete_done(cls, done_spec: Composite, data: TensorDictBase) -> TensorDictBase:
        """No-op: :meth:`_output` emits every done key in its full shape, so there is nothing to
        complete (TorchRL's ``TransformedEnv`` skips this step the same way; a test checks that
        ``EnvBase._complete_done`` leaves this env's outputs unchanged), which saves its per-step
        work on every done key."""
        return data

    # -- helpers -------------------------------------------------------------------------------

    def _redraw(self, mask: Tensor | None) -> Tensor | None:
        """New episodes in the envs of the ``(N,)`` bool ``mask`` (all when None); returns their indices.

        Fresh cells are drawn for all ``N`` envs and kept only where masked, so the generator
        advances by the same amount whatever the mask (episodes do not depend on the reset path).
        """
        n, g = self.batch_size[0], self.size
        cells = torch.randint(0, g, (2, n, NUM_AGENTS, 2), generator=self._rng).to(self.device)
        if mask is None:
            self.loc.copy_(cells[0])
            self.goal.copy_(cells[1])
            self.oracle_steps.copy_(manhattan(cells[0], cells[1]).amax(-1, keepdim=True))
            self.step_count.zero_()
            return None
        idx = mask.nonzero().squeeze(-1)
        loc, goal = cells[:, idx]
        self.loc[idx] = loc
        self.goal[idx] = goal
        self.oracle_steps[idx] = manhattan(loc, goal).amax(-1, keepdim=True)
        self.step_count[idx] = 0
        return idx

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
        # constructor's checks, as TorchRL's own GymLikeEnv does: on every step they would redo what
        # this method guarantees by construction; check_env_specs in the tests guards the shapes.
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
        self._stepped[0] = None
        self.loc.copy_(loc)
        self.goal.copy_(goal)
        self.step_count.zero_()
        self.oracle_steps.copy_(manhattan(self.loc, self.goal).amax(-1, keepdim=True))
        false = torch.zeros(n, 1, dtype=torch.bool, device=self.device)
        return self._output(false, false)
