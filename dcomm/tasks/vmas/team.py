"""Every agent of a batched TorchRL multi-agent env in one group, as the communicating agents read it:
:class:`OneGroup`.

The policies (:mod:`dcomm.tasks.vmas.agents`) and the update read one group, ``"agents"``, whose
observations share one width and whose actions one count, with ``done`` at the root. An env with
several groups (PettingZoo's ``speaker`` and ``listener``, VMAS's ``adversary`` and ``agent``) or
agents of different sizes is seen through :class:`OneGroup`:

* agent ``i`` is the ``i``-th agent of the groups in the order of the env's action spec;
* its observation is its own, flattened, zero-padded to the widest agent's;
* its action is one of the largest count of any agent's; the env receives ``action % n_i``
  (``n_i``: agent ``i``'s own count), so every action of the padded range is one of its own;
* its reward is its own (a group's, or the root's for every agent);
* ``done``, ``terminated`` and ``truncated`` are the env's root flags, and an episode is cut
  (truncated) at ``max_steps`` steps, which the env need not know.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Categorical, Composite, Unbounded
from torchrl.envs import EnvBase, Transform

from dcomm.rl.keys import GROUP, POSITION


@dataclass(frozen=True)
class Member:
    """One of the env's groups, as :class:`OneGroup` lays it out: agents ``start .. start + count``."""

    group: str
    start: int
    count: int
    obs_size: int
    actions: int


def members(env: EnvBase) -> list[Member]:
    """The groups of ``env``: every top-level entry of its action spec holding a discrete ``action``
    of shape ``(*batch, agents)``, with an ``observation`` of shape ``(*batch, agents, ...)`` beside it."""
    out, start = [], 0
    lead = len(env.batch_size)
    for group in env.full_action_spec.keys():
        action = env.full_action_spec.get((group, "action"), None) if isinstance(group, str) else None
        obs = env.full_observation_spec.get((group, "observation"), None) if action is not None else None
        if action is None or obs is None:
            raise ValueError(f"the env's action spec entry {group!r} is no agent group with an 'action' "
                             f"and an 'observation' (got action spec keys {list(env.full_action_spec.keys())})")
        n = getattr(getattr(action, "space", None), "n", None)
        if n is None or action.shape.numel() == 0 or len(action.shape) != lead + 1:
            raise ValueError(f"group {group!r}: dcomm's agents take discrete actions, one per agent "
                             f"(a Categorical of shape (*batch, agents)); got {type(action).__name__} "
                             f"of shape {tuple(action.shape)}")
        count = action.shape[-1]
        size = int(torch.Size(obs.shape[lead + 1:]).numel())
        out.append(Member(group, start, count, size, int(n)))
        start += count
    if not out:
        raise ValueError("the env has no agent group (its action spec is empty)")
    return out


class OneGroup(EnvBase):
    """``env``'s agents in one group ``"agents"`` (module docstring), episodes cut at ``max_steps``.

    Args:
        env: a batched TorchRL env (``batch_size`` ``(num_envs,)``) with one or more agent groups.
        max_steps: the longest episode; the env's own end comes first where it is sooner.
        actions: per group, the count of actions that matter, where it is less than the env's (MPE's
            silenced agents: their moves only); the env gets ``action % count``.
    """

    def __init__(self, env: EnvBase, max_steps: int, actions: Optional[dict[str, int]] = None) -> None:
        if len(env.batch_size) != 1:
            raise ValueError(f"the env must be batched as (num_envs,), got batch_size {tuple(env.batch_size)}")
        super().__init__(batch_size=env.batch_size, device=env.device)
        self.env, self.max_steps = env, int(max_steps)
        self.members = [Member(m.group, m.start, m.count, m.obs_size, min(m.actions, (actions or {}).get(m.group, m.actions)))
                        for m in members(env)]
        self.n_agents = sum(m.count for m in self.members)
        self.obs_size = max(m.obs_size for m in self.members)
        self.actions = max(m.actions for m in self.members)
        self.heterogeneous = len({(m.obs_size, m.actions) for m in self.members}) > 1
        self.steps = torch.zeros(self.batch_size[0], dtype=torch.long)
        b, a = self.batch_size[0], self.n_agents
        self.observation_spec = Composite({GROUP: Composite(
            observation=Unbounded((b, a, self.obs_size), dtype=torch.float32), shape=(b, a))}, shape=(b,))
        self.action_spec = Composite({GROUP: Composite(
            action=Categorical(self.actions, (b, a), dtype=torch.long), shape=(b, a))}, shape=(b,))
        self.reward_spec = Composite({GROUP: Composite(reward=Unbounded((b, a, 1)), shape=(b, a))}, shape=(b,))
        self.done_spec = Composite({k: Categorical(2, (b, 1), dtype=torch.bool)
                                    for k in ("done", "terminated", "truncated")}, shape=(b,))

    def _group(self, **values: torch.Tensor) -> TensorDict:
        return TensorDict(values, [self.batch_size[0], self.n_agents])

    def _observation(self, td: TensorDictBase) -> torch.Tensor:
        b = self.batch_size[0]
        out = torch.zeros(b, self.n_agents, self.obs_size)
        for m in self.members:
            obs = td.get((m.group, "observation")).reshape(b, m.count, -1)
            out[:, m.start:m.start + m.count, :m.obs_size] = obs.float()
        return out

    def _flags(self, td: TensorDictBase, cut: torch.Tensor) -> dict[str, torch.Tensor]:
        b = self.batch_size[0]
        zero = torch.zeros(b, 1, dtype=torch.bool)
        terminated = td.get("terminated", zero).reshape(b, 1).bool()
        truncated = td.get("truncated", zero).reshape(b, 1).bool() | cut.view(b, 1)
        done = td.get("done", zero).reshape(b, 1).bool() | terminated | truncated
        return {"done": done, "terminated": terminated, "truncated": truncated}

    def _reset(self, tensordict: Optional[TensorDictBase] = None, **kwargs) -> TensorDictBase:
        b = self.batch_size[0]
        mask = None if tensordict is None else tensordict.get("_reset", None)
        if mask is None or bool(mask.all()):
            inner = self.env.reset()
            self.steps.zero_()
        else:
            mask = mask.reshape(b).bool()
            request = TensorDict({key: mask.view(b, *([1] * (len(spec.shape) - 1))).expand(spec.shape).clone()
                                  for key, spec in ((k, self.env.full_done_spec[_done_of(k)])
                                                    for k in self.env.reset_keys)}, [b])
            inner = self.env.reset(request)
            self.steps[mask] = 0
        return TensorDict({GROUP: self._group(observation=self._observation(inner)),
                           **self._flags(TensorDict({}, [b]), torch.zeros(b, dtype=torch.bool))}, [b])

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        b = self.batch_size[0]
        action = tensordict.get((GROUP, "action"))
        inner = TensorDict({(m.group, "action"): action[:, m.start:m.start + m.count] % m.actions
                            for m in self.members}, [b])
        out = self.env.step(inner).get("next")
        self.steps += 1
        reward = torch.zeros(b, self.n_agents, 1)
        for m in self.members:
            r = out.get((m.group, "reward"), None)
            r = out.get("reward").reshape(b, 1, 1).expand(b, m.count, 1) if r is None else r.reshape(b, m.count, 1)
            reward[:, m.start:m.start + m.count] = r.float()
        return TensorDict({GROUP: self._group(observation=self._observation(out), reward=reward),
                           **self._flags(out, self.steps >= self.max_steps)}, [b])

    def _set_seed(self, seed: Optional[int]) -> None:
        self.env.set_seed(seed)


class AgentPositions(Transform):
    """Writes every agent's position ``("agents", "position")`` ``(num_envs, A, 2)`` (VMAS's ``state.pos``) at
    each reset and step, for a topology by position (``model.topology=knearest``). The env must be a VMAS env
    of one group ``"agents"``, its agents in the world's order.

    Example::

        >>> env = TransformedEnv(VmasEnv("navigation", num_envs=4, n_agents=3), AgentPositions())
        >>> env.rollout(10)["agents", "position"].shape
        torch.Size([4, 10, 3, 2])
    """

    def __init__(self) -> None:
        super().__init__(in_keys=[], out_keys=[POSITION])

    def _positions(self) -> torch.Tensor:
        world = self.parent.base_env._env.world
        return torch.stack([agent.state.pos for agent in world.agents], -2).float()

    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        next_tensordict.set(POSITION, self._positions())
        return next_tensordict

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        return self._call(tensordict_reset)

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        group = observation_spec[GROUP]
        group["position"] = Unbounded((*group.shape, 2), dtype=torch.float32, device=group.device)
        return observation_spec


def _done_of(reset_key) -> tuple:
    """The done key beside a reset key (``"_reset"`` -> ``"done"``, ``(g, "_reset")`` -> ``(g, "done")``)."""
    return (*reset_key[:-1], "done") if isinstance(reset_key, tuple) else ("done",)


__all__ = ["AgentPositions", "Member", "OneGroup", "members"]
