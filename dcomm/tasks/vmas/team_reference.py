"""``team_reference``: a team of ``N`` agents where each agent's goal is known only to another agent.

dcomm's own scenario on VMAS's physics (:class:`TeamReference`), the ``N``-agent version of
``simple_reference``. There are ``L`` landmarks and ``N`` agents, all placed uniformly in ``[-1, 1]^2`` at
each reset of each environment, and each agent gets a goal landmark drawn per environment. Agent ``i``
sees its own position and velocity, every landmark relative to itself (in a fixed order) and the position
of the goal of agent ``i + 1 (mod N)``, never its own: its own goal reaches it only from agent ``i - 1``
through the dcomm channel. (A goal's position, not its index, so a receiver that is told it needs only a
difference of positions to head there, not a choice among the landmarks.) Every agent gets the team reward
``-(1/N) sum_j |p_j - l_{g_j}|`` (the mean distance of the agents to their goals), so returns keep one scale
across ``N``; with ``shared_reward=False`` agent ``j`` gets its own ``-|p_j - l_{g_j}|`` instead (the team
return, the agents' mean, is the same number; each agent's advantage is then its own). Agents are silent
(no env communication), do not collide and do not observe one another, so no movement can signal.

Why dcomm's own: none of VMAS's scenarios (1.5) hides each agent's goal from itself at any ``N`` (its
``simple_reference`` is two agents, its ``navigation`` shows each agent its own goal), so there the channel
is not needed to do well. Here, without it, an agent can do no better than a point that is near every
landmark on average; with it, each agent can go to its own goal.

The task's defaults: topology ``ring`` (agent ``i`` hears ``i - 1`` and ``i + 1``; at ``N = 2`` each hears
the other), weights shared by all agents. Keyword arguments: ``n_agents`` (``N >= 2``, default 4),
``landmarks`` (``L >= 2``, default 3), ``shared_reward`` (default true). Observations: ``6 + 2 L`` numbers:
``[position (2), velocity (2), landmarks relative to the agent (2 L), the next agent's goal (2)]``.

Example::

    >>> from torchrl.envs.libs.vmas import VmasEnv
    >>> env = VmasEnv(TeamReference(), num_envs=8, continuous_actions=False, max_steps=100, n_agents=4)
    >>> env.rollout(10)["agents", "observation"].shape
    torch.Size([8, 10, 4, 12])
"""

from __future__ import annotations

from typing import Final

import torch
from torch import Tensor
from vmas.simulator.core import Agent, Landmark, Sphere, World
from vmas.simulator.scenario import BaseScenario
from vmas.simulator.utils import ScenarioUtils

DEFAULTS: Final = {"n_agents": 4, "landmarks": 3, "shared_reward": True}


def obs_size(landmarks: int) -> int:
    """Observation width: position and velocity (4), landmarks relative to the agent (2 L), the next agent's
    goal position (2)."""
    return 6 + 2 * landmarks


def redraw(world: World, goal: Tensor, landmarks: int, env_index: int | None) -> None:
    """A reset: new goals ``goal`` ``(batch, columns)`` among ``landmarks``, then every agent's and landmark's
    position uniform in ``[-1, 1]^2``; in every environment, or in ``env_index`` alone."""
    n = world.batch_dim if env_index is None else 1
    drawn = torch.randint(0, landmarks, (n, goal.shape[1]), device=world.device)
    if env_index is None:
        goal[:] = drawn
    else:
        goal[env_index] = drawn[0]
    for entity in (*world.agents, *world.landmarks):
        pos = torch.zeros((n, world.dim_p), device=world.device).uniform_(-1.0, 1.0)
        entity.set_pos(pos, batch_index=env_index)


class TeamReference(BaseScenario):
    """``N`` agents, ``L`` landmarks; ``goal[:, j]`` is agent ``j``'s goal, seen only by agent ``j - 1``."""

    topology, edges, share_params = "ring", None, True  # the task's defaults for this scenario

    def make_world(self, batch_dim: int, device: torch.device, **kwargs) -> World:
        n = int(kwargs.pop("n_agents", DEFAULTS["n_agents"]))
        landmarks = int(kwargs.pop("landmarks", DEFAULTS["landmarks"]))
        self.shared_reward = bool(kwargs.pop("shared_reward", DEFAULTS["shared_reward"]))
        ScenarioUtils.check_kwargs_consumed(kwargs)
        if n < 2 or landmarks < 2:
            raise ValueError(f"team_reference needs n_agents >= 2 and landmarks >= 2, got {n} and {landmarks}")
        world = World(batch_dim=batch_dim, device=device, dim_c=0)
        for i in range(n):
            world.add_agent(Agent(name=f"agent_{i}", collide=False, silent=True))
        for i in range(landmarks):
            world.add_landmark(Landmark(name=f"landmark {i}", collide=False, shape=Sphere(radius=0.04)))
        self.goal = torch.zeros(batch_dim, n, dtype=torch.long, device=device)
        return world

    @property
    def n_agents(self) -> int:
        return len(self.world.agents)

    def reset_world_at(self, env_index: int | None = None) -> None:
        redraw(self.world, self.goal, len(self.world.landmarks), env_index)  # self.goal: (batch, n_agents)

    def landmark_pos(self) -> Tensor:
        """``(batch, L, 2)``."""
        return torch.stack([landmark.state.pos for landmark in self.world.landmarks], 1)

    def goal_pos(self) -> Tensor:
        """``(batch, N, 2)``: each agent's goal landmark's position."""
        return self.landmark_pos().gather(1, self.goal.unsqueeze(-1).expand(-1, -1, self.world.dim_p))

    def distances(self) -> Tensor:
        """``(batch, N)``: each agent's distance to its goal landmark."""
        pos = torch.stack([agent.state.pos for agent in self.world.agents], 1)
        return torch.linalg.vector_norm(pos - self.goal_pos(), dim=-1)

    def reward(self, agent: Agent) -> Tensor:
        if agent is self.world.agents[0]:  # every agent's reward, computed once per step
            self._rewards = -self.distances()
        if self.shared_reward:
            return self._rewards.mean(-1)
        return self._rewards[:, self.world.agents.index(agent)]

    def observation(self, agent: Agent) -> Tensor:
        i = self.world.agents.index(agent)
        rel = [landmark.state.pos - agent.state.pos for landmark in self.world.landmarks]
        told = self.goal_pos()[:, (i + 1) % self.n_agents]
        return torch.cat([agent.state.pos, agent.state.vel, *rel, told], -1)


__all__ = ["DEFAULTS", "TeamReference", "obs_size"]
