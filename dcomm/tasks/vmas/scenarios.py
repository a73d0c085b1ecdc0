"""VMAS scenarios whose agents can only talk through a dcomm channel.

VMAS's ``simple_reference`` and ``simple_speaker_listener`` draw one goal landmark for the whole
batch of environments and redraw it only when every environment resets at once, and their agents
talk through the env's own continuous communication (``dim_c``). Here every environment draws its
own goals at each of its resets, and every agent is silent (``dim_c = 0``), so the only way a
private observation reaches another agent is a dcomm channel. Physics, rewards and the rest of the
observations are VMAS's.

* :class:`Reference` (``simple_reference``): two agents and three coloured landmarks; agent ``i``
  sees its velocity, the landmarks relative to itself and the colour of the landmark its partner
  must reach, never its own. Both get ``-(|p_1 - l_{g_0}| + |p_0 - l_{g_1}|)``.
* :class:`SpeakerListener` (``simple_speaker_listener``): ``agent_0`` (the speaker) cannot move and
  sees only the goal's colour; ``agent_1`` (the listener) sees its velocity and the landmarks and
  must reach the goal; both get ``-|p_1 - l_g|``. Both observations share one layout (the other
  agent's part is zeros), so the two agents form one TorchRL group.

Observations (11 numbers): ``[velocity (2), landmarks relative to the agent (3 x 2), goal colour (3)]``.

The env's own communication stays available as a reference (``comm = C > 0``, ``env.comm``): each
agent then has a discrete communication action of ``C`` symbols besides its move (VMAS's flat action,
``9 C`` choices; a one-hot ``state.c``), and its observation ends with the ``C`` numbers its partner
sent at the last step, as in VMAS's own scenarios (the listener speaks too, so that both agents keep
one action space).
"""

from __future__ import annotations

from typing import Final

import torch
from torch import Tensor
from vmas.simulator.core import Agent, Landmark, Sphere, World
from vmas.simulator.scenario import BaseScenario
from vmas.simulator.utils import ScenarioUtils

LANDMARKS: Final = 3
COLOURS: Final = ((0.75, 0.25, 0.25), (0.25, 0.75, 0.25), (0.25, 0.25, 0.75))
OBS_SIZE: Final = 2 + 2 * LANDMARKS + 3


class _Landmarks(BaseScenario):
    """Shared parts: three coloured landmarks, silent agents, positions uniform in ``[-1, 1]^2``.

    Class attributes: ``goal_columns`` (goals per env), and the task's defaults for the scenario:
    ``topology`` and ``edges`` (who hears whom, :class:`~dcomm.rl.comm.Topology`) and ``share_params``.
    """

    goal_columns: int = 1
    topology: str = "pairs"
    edges: tuple[tuple[int, int], ...] | None = None
    share_params: bool = True

    def _build_world(self, batch_dim: int, device: torch.device, agents: list[Agent], comm: int = 0) -> World:
        world = World(batch_dim=batch_dim, device=device, dim_c=comm)  # comm = 0: no env communication at all
        for agent in agents:
            world.add_agent(agent)
        for i in range(LANDMARKS):
            world.add_landmark(Landmark(name=f"landmark {i}", collide=False, shape=Sphere(radius=0.04),
                                        color=COLOURS[i]))
        self.colours = torch.tensor(COLOURS, device=device)
        self.goal = torch.zeros(batch_dim, self.goal_columns, dtype=torch.long, device=device)
        return world

    def reset_world_at(self, env_index: int | None = None) -> None:
        redraw(self.world, self.goal, LANDMARKS, env_index)

    def landmark_pos(self) -> Tensor:
        """``(batch, landmarks, 2)``."""
        return torch.stack([landmark.state.pos for landmark in self.world.landmarks], 1)

    def goal_pos(self, column: int) -> Tensor:
        """``(batch, 2)``: position of each env's goal landmark ``self.goal[:, column]``."""
        index = self.goal[:, column].view(-1, 1, 1).expand(-1, 1, self.world.dim_p)
        return self.landmark_pos().gather(1, index).squeeze(1)

    def goal_colour(self, column: int) -> Tensor:
        return self.colours[self.goal[:, column]]

    def _view(self, agent: Agent) -> Tensor:
        """Velocity and landmarks relative to ``agent``: ``(batch, 8)``."""
        rel = [landmark.state.pos - agent.state.pos for landmark in self.world.landmarks]
        return torch.cat([agent.state.vel, *rel], -1)

    def _heard(self, speaker: Agent, obs: Tensor) -> Tensor:
        """``obs`` followed by what ``speaker`` sent through the env at the last step (env communication only)."""
        return torch.cat([obs, speaker.state.c], -1) if self.world.dim_c else obs  # with comm, every agent speaks


class Reference(_Landmarks):
    """``simple_reference`` with a goal pair per environment and no env communication.

    ``goal[:, i]`` is the landmark agent ``i`` knows: the one its partner ``1 - i`` must reach.
    """

    goal_columns = 2
    topology, edges, share_params = "pairs", None, True  # the task's defaults for this scenario

    def make_world(self, batch_dim: int, device: torch.device, **kwargs) -> World:
        comm = int(kwargs.pop("comm", 0))
        ScenarioUtils.check_kwargs_consumed(kwargs)
        return self._build_world(batch_dim, device, [Agent(name=f"agent_{i}", collide=False, silent=not comm)
                                               for i in range(2)], comm)

    def reward(self, agent: Agent) -> Tensor:
        if agent is self.world.agents[0]:  # the team reward, computed once per step
            a0, a1 = self.world.agents
            self._reward = -(torch.linalg.vector_norm(a1.state.pos - self.goal_pos(0), dim=-1)
                             + torch.linalg.vector_norm(a0.state.pos - self.goal_pos(1), dim=-1))
        return self._reward

    def observation(self, agent: Agent) -> Tensor:
        i = self.world.agents.index(agent)
        return self._heard(self.world.agents[1 - i], torch.cat([self._view(agent), self.goal_colour(i)], -1))


class SpeakerListener(_Landmarks):
    """``simple_speaker_listener`` with a goal per environment and no env communication.

    ``agent_0`` speaks (immovable; sees the goal's colour), ``agent_1`` listens (moves; sees the landmarks).
    """

    topology, edges, share_params = "graph", ((0, 1),), False  # the speaker talks, the listener hears

    def make_world(self, batch_dim: int, device: torch.device, **kwargs) -> World:
        comm = int(kwargs.pop("comm", 0))
        ScenarioUtils.check_kwargs_consumed(kwargs)
        speaker = Agent(name="agent_0", collide=False, movable=False, silent=not comm, shape=Sphere(radius=0.075))
        # with env communication the listener has the same comm action (one TorchRL group needs one
        # action space); what it says reaches only the speaker, which cannot move
        listener = Agent(name="agent_1", collide=False, silent=not comm, shape=Sphere(radius=0.075))
        return self._build_world(batch_dim, device, [speaker, listener], comm)

    def reward(self, agent: Agent) -> Tensor:
        listener = self.world.agents[1]
        return -torch.linalg.vector_norm(listener.state.pos - self.goal_pos(0), dim=-1)

    def observation(self, agent: Agent) -> Tensor:
        speaker, listener = self.world.agents
        if agent is speaker:
            return self._heard(listener, torch.cat([torch.zeros_like(self._view(agent)), self.goal_colour(0)], -1))
        return self._heard(speaker, torch.cat([self._view(agent), torch.zeros_like(self.goal_colour(0))], -1))


SCENARIOS: Final[dict[str, type[_Landmarks]]] = {
    "simple_reference": Reference,
    "simple_speaker_listener": SpeakerListener,
}

from dcomm.tasks.vmas.team_reference import TeamReference, redraw  # noqa: E402

#: every scenario of dcomm's own, by name: the two above and the N-agent team_reference
OURS: Final[dict[str, type[BaseScenario]]] = {**SCENARIOS, "team_reference": TeamReference}

__all__ = ["COLOURS", "LANDMARKS", "OBS_SIZE", "OURS", "Reference", "SCENARIOS", "SpeakerListener"]
