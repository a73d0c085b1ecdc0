"""A TorchRL env built here, as a researcher's own factory would return it: ``make_env(num_envs, seed)``.

Tell me yours: at every step each of two agents sees a private symbol ``s_i`` in ``0..symbols-1``
(one-hot), drawn afresh, and picks one of ``symbols`` actions; each gets reward 1 where its action
is its partner's symbol of this step, else 0. Nothing in an agent's observation says anything about
its partner's symbol, so without a channel the best return is chance (``1 / symbols`` a step); with one,
a message of ``log2(symbols)`` bits per step is enough for 1. The env never ends an episode: dcomm
cuts them at ``env.max_steps``.

TorchRL style: the specs in ``__init__``, one agent group ``"agents"``, ``done`` at the root.
"""

from __future__ import annotations

from typing import Optional

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

AGENTS = 2


class TellMeYours(EnvBase):
    """Two agents, each with a private symbol a step; reward for naming the partner's (module docstring)."""

    def __init__(self, num_envs: int, symbols: int = 4, seed: int = 0) -> None:
        super().__init__(batch_size=torch.Size([num_envs]))
        self.symbols = symbols
        self.gen = torch.Generator().manual_seed(seed)
        b, a = num_envs, AGENTS
        self.observation_spec = Composite(agents=Composite(observation=Unbounded((b, a, symbols)), shape=(b, a)),
                                          shape=(b,))
        self.action_spec = Composite(agents=Composite(action=Categorical(symbols, (b, a)), shape=(b, a)), shape=(b,))
        self.reward_spec = Composite(agents=Composite(reward=Unbounded((b, a, 1)), shape=(b, a)), shape=(b,))
        self.done_spec = Composite(done=Categorical(2, (b, 1), dtype=torch.bool),
                                   terminated=Categorical(2, (b, 1), dtype=torch.bool), shape=(b,))
        self.symbol = torch.zeros(b, a, dtype=torch.long)

    def _draw(self, which: torch.Tensor) -> None:
        fresh = torch.randint(self.symbols, self.symbol.shape, generator=self.gen)
        self.symbol = torch.where(which.view(-1, 1), fresh, self.symbol)

    def _out(self, **extra: torch.Tensor) -> TensorDict:
        b = self.batch_size[0]
        group = TensorDict({"observation": torch.nn.functional.one_hot(self.symbol, self.symbols).float(), **extra},
                           [b, AGENTS])
        no = torch.zeros(b, 1, dtype=torch.bool)
        return TensorDict({"agents": group, "done": no, "terminated": no.clone()}, [b])

    def _reset(self, tensordict: Optional[TensorDictBase] = None, **kwargs) -> TensorDict:
        mask = None if tensordict is None else tensordict.get("_reset", None)
        self._draw(torch.ones(self.batch_size[0], dtype=torch.bool) if mask is None else mask.reshape(-1))
        return self._out()

    def _step(self, tensordict: TensorDictBase) -> TensorDict:
        action = tensordict.get(("agents", "action"))
        reward = (action == self.symbol.flip(-1)).float().unsqueeze(-1)  # agent i names its partner's symbol
        self._draw(torch.ones(self.batch_size[0], dtype=torch.bool))
        return self._out(reward=reward)

    def _set_seed(self, seed: Optional[int]) -> None:
        self.gen.manual_seed(0 if seed is None else seed)


def make_env(num_envs: int, seed: int, symbols: int = 4) -> TellMeYours:
    """The factory ``env.factory=factory_env.envs:make_env`` names (``env.kwargs.symbols`` passed on)."""
    return TellMeYours(num_envs, symbols, seed)
