"""Episode statistics of training batches, evaluation episodes, and the bits of the messages they carried
(the names of ``docs/bits.md``); the message codes and send on change are :mod:`dcomm.rl.message_bits`."""

from __future__ import annotations

import math
from typing import Any

import torch
from tensordict import TensorDictBase
from torchrl.envs.utils import ExplorationType, set_exploration_type

from dcomm.rl.keys import MSG_BITS, REPLAYED_KEYS
from dcomm.rl.message_bits import entropy_bits, message_code_bits, vocabulary_bits  # noqa: F401  (re-exported)
from dcomm.tasks.gridnav.dynamics import oracle_return
from dcomm.tasks.gridnav.env import GridNavEnv
from dcomm.rl.keys import GROUP


class EpisodeStats:
    """Team return, length, success and oracle ratio of the episodes that ended, per window."""

    _WINDOW = ("returns", "lengths", "success", "oracle", "bits")

    def __init__(self, num_envs: int) -> None:
        self.ret = torch.zeros(num_envs)
        self.clear()

    def clear(self) -> None:
        self.returns: list[torch.Tensor] = []
        self.lengths: list[torch.Tensor] = []
        self.success: list[torch.Tensor] = []
        self.oracle: list[torch.Tensor] = []
        self.bits: list[torch.Tensor] = []

    def state_dict(self) -> dict[str, Any]:
        return {"ret": self.ret.clone(), **{k: list(getattr(self, k)) for k in self._WINDOW}}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.ret = state["ret"].clone()
        for key in self._WINDOW:
            setattr(self, key, list(state[key]))

    def update(self, data: TensorDictBase) -> None:
        """``data``: one collector batch ``(N, T)``."""
        nxt = data["next"]
        reward = nxt[GROUP, "reward"][..., 0, 0]  # (N, T): team reward
        done = nxt["done"][..., 0]
        for t in range(reward.shape[1]):
            self.ret += reward[:, t]
            d = done[:, t]
            if d.any():
                self.returns.append(self.ret[d].clone())
                self.lengths.append(nxt["step_count"][d, t, 0].float())
                self.success.append(nxt["terminated"][d, t, 0].float())
                self.oracle.append(nxt["oracle_steps"][d, t, 0].float().clamp_min(1.0))
                self.ret[d] = 0.0
        self.bits.append(data[MSG_BITS].reshape(-1).float())

    def summary(self) -> dict[str, float]:
        out = {"episodes": sum(len(r) for r in self.returns)}
        if out["episodes"]:
            lengths = torch.cat(self.lengths)
            out.update(mean_return=float(torch.cat(self.returns).mean()), mean_length=float(lengths.mean()),
                       success_rate=float(torch.cat(self.success).mean()),
                       len_over_oracle=float(lengths.mean() / torch.cat(self.oracle).mean()))
        else:
            out.update(mean_return=math.nan, mean_length=math.nan, success_rate=math.nan, len_over_oracle=math.nan)
        out["payload_bits_per_message"] = float(torch.cat(self.bits).mean()) if self.bits else math.nan
        return out


@torch.no_grad()
def evaluate(env: GridNavEnv, actor, exploration: ExplorationType, comm=None) -> dict[str, Any]:
    """One episode in each of the env's ``N`` slots (from its current seed), until all are done.

    ``return_over_oracle`` is the mean team return over the mean shortest-path return. With
    ``comm`` given, ``"symbols"`` holds every message sent ``(messages, n)`` (channels that send symbols)
    and ``"previous"`` each one's predecessor from the same sender (``-1`` rows at episode start).
    """
    n = env.batch_size[0]
    td = env.reset()
    ret, length, success = torch.zeros(n), torch.zeros(n), torch.zeros(n, dtype=torch.bool)
    oracle = td["oracle_steps"][:, 0].float().clamp_min(1.0)
    best = oracle_return(env.loc, env.goal, env.weights)
    active = torch.ones(n, dtype=torch.bool)
    bits, symbols, previous, last = [], [], [], None
    with set_exploration_type(exploration):
        for _ in range(env.max_steps):
            td = actor(td.exclude(*REPLAYED_KEYS))
            bits.append(td[MSG_BITS][active].reshape(-1))
            if comm is not None and comm.last_symbols is not None:
                sym = comm.last_symbols
                before = torch.full_like(sym, -1) if last is None else last
                symbols.append(sym[active].reshape(-1, sym.shape[-1]))
                previous.append(before[active].reshape(-1, sym.shape[-1]))
                last = sym.clone()
            nxt = env.step(td)["next"]
            ret += torch.where(active, nxt[GROUP, "reward"][:, 0, 0], 0.0)
            length += active.float()
            done = nxt["done"][:, 0]
            success |= active & nxt["terminated"][:, 0]
            active &= ~done
            if not active.any():
                break
            td = nxt
    out: dict[str, Any] = {
        "episodes": n, "mean_return": float(ret.mean()), "mean_length": float(length.mean()),
        "success_rate": float(success.float().mean()), "len_over_oracle": float(length.mean() / oracle.mean()),
        "return_over_oracle": float(ret.mean() / best.mean()),
        "payload_bits_per_message": float(torch.cat(bits).float().mean()),
    }
    if symbols:
        out["symbols"], out["previous"] = torch.cat(symbols), torch.cat(previous)
    return out
