"""The relay game as a TorchRL env, so a trained relay runs as two agents at execution.

Each episode is one step: agent 0 (the sender) sees a one-hot item, agent 1 (the receiver) sees
nothing, and both name an item; the team's reward is 1 when the receiver names the sender's item.
Only the dcomm channel carries the item from one to the other.
"""

from __future__ import annotations

from typing import Optional

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from dcomm.rl.keys import GROUP

AGENTS = 2


class RelayEnv(EnvBase):
    """``num_envs`` relay games side by side.

    Keyword Args:
        items (int): how many items there are (>= 2). Default: ``16``.
        num_envs (int): games in the batch. Default: ``8``.
        seed (int, optional): seed of the env's generator. Default: ``None``.

    Keys: ``("agents", "observation")`` ``(N, 2, items)``, ``("agents", "action")`` ``(N, 2)``,
    ``("agents", "reward")`` ``(N, 2, 1)``, ``"done"`` ``(N, 1)`` (always True after the step).

    Examples:
        >>> env = RelayEnv(items=4, num_envs=3, seed=0)
        >>> td = env.rollout(1)
        >>> td["next", "agents", "reward"].shape
        torch.Size([3, 1, 2, 1])
    """

    max_steps = 1

    def __init__(self, *, items: int = 16, num_envs: int = 8, seed: Optional[int] = None) -> None:
        super().__init__(batch_size=torch.Size([num_envs]))
        self.items, n, group = items, num_envs, (num_envs, AGENTS)
        self.full_observation_spec = Composite(
            {GROUP: Composite(observation=Bounded(0.0, 1.0, shape=(*group, items), dtype=torch.float32),
                              shape=group)}, shape=(n,))
        self.full_action_spec = Composite(
            {GROUP: Composite(action=Categorical(items, shape=group, dtype=torch.int64), shape=group)}, shape=(n,))
        self.full_reward_spec = Composite(
            {GROUP: Composite(reward=Unbounded(shape=(*group, 1), dtype=torch.float32), shape=group)}, shape=(n,))
        self.full_done_spec = Composite(
            {k: Categorical(2, shape=(n, 1), dtype=torch.bool) for k in ("done", "terminated", "truncated")},
            shape=(n,))
        self.item = torch.zeros(n, dtype=torch.long)
        self.rng = torch.Generator()
        self.set_seed(seed)

    def _set_seed(self, seed: Optional[int]) -> None:
        if seed is None:
            seed = int(torch.empty((), dtype=torch.int64).random_())
        self.rng.manual_seed(seed)

    def _observation(self) -> torch.Tensor:
        obs = torch.zeros(*self.batch_size, AGENTS, self.items)
        obs[:, 0] = torch.nn.functional.one_hot(self.item, self.items).float()
        return obs

    def _reset(self, tensordict: Optional[TensorDictBase] = None, **kwargs) -> TensorDictBase:
        self.item = torch.randint(0, self.items, self.batch_size, generator=self.rng)
        flags = torch.zeros(*self.batch_size, 1, dtype=torch.bool)
        return TensorDict({GROUP: TensorDict({"observation": self._observation()}, [*self.batch_size, AGENTS]),
                           "done": flags, "terminated": flags.clone(), "truncated": flags.clone()}, self.batch_size)

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        guess = tensordict[GROUP, "action"][:, 1]
        reward = (guess == self.item).float().view(-1, 1, 1).expand(-1, AGENTS, 1)
        done = torch.ones(*self.batch_size, 1, dtype=torch.bool)
        return TensorDict({GROUP: TensorDict({"observation": self._observation(), "reward": reward.clone()},
                                             [*self.batch_size, AGENTS]),
                           "done": done, "terminated": done.clone(), "truncated": ~done}, self.batch_size)


__all__ = ["RelayEnv"]
