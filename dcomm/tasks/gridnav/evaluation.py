"""Episode statistics of training batches, evaluation episodes, and the bits of the messages they carried
(the names of ``docs/bits.md``)."""

from __future__ import annotations

import math
from typing import Any, Optional

import torch
from tensordict import TensorDictBase
from torchrl.envs.utils import ExplorationType, set_exploration_type

from dcomm.channels import Channel
from dcomm.bits.ans import stream_bits
from dcomm.bits.huffman import MessageCodebook
from dcomm.bits.priors import fit_table
from dcomm.rl.keys import MSG_BITS, REPLAYED_KEYS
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


def message_code_bits(channel: Channel, fit: torch.Tensor, test: torch.Tensor, fit_previous: Optional[torch.Tensor] = None,
              test_previous: Optional[torch.Tensor] = None) -> dict[str, float]:
    """Bits per message on ``test`` messages ``(messages, n)``: ``framed_bits_per_message``, the
    channel's own framed stream (:meth:`Channel.wire_bits`), and ``huffman_bits_per_message``, the
    whole-message Huffman code fitted on ``fit`` (held-out episodes) of
    :class:`dcomm.bits.huffman.MessageCodebook` over the channel's alphabet; both really encoded and
    decoded. With the predecessors given, also ``huffman_repeat_bits_per_message``: the code with a
    repeat codeword (the receiver holds the sender's previous message).
    """
    count, levels = test.shape[0], channel.alphabet_size
    book = MessageCodebook.fit(fit, levels)
    out = {"framed_bits_per_message": channel.wire_bits(test) / count,
           "huffman_bits_per_message": book.coded_bits(test) / count,
           "codebook_messages": len(book.codes) - 1,
           "distinct_messages": int(torch.unique(test, dim=0).shape[0])}
    if fit_previous is not None and test_previous is not None:
        memory = MessageCodebook.fit(fit, levels, previous=fit_previous)
        out["huffman_repeat_bits_per_message"] = memory.coded_bits(test, test_previous) / count
        out["repeat_rate"] = float((test == test_previous).all(-1).float().mean())
    return out


def entropy_bits(channel: Channel, fit: torch.Tensor, test: torch.Tensor, fit_previous: torch.Tensor,
                 test_previous: torch.Tensor) -> dict[str, float]:
    """Entropy-coded bits of ``test`` messages ``(messages, n)``, under priors fitted on ``fit``
    (held-out episodes), every stream decoded and checked, headers included:

    * ``entropy_bits_per_message``: every step's message, one ANS stream under the factorized prior;
    * send on change (the receiver holds the last message it got; a ``-1`` predecessor row marks
      an episode's first step, whose message is always sent): after the first step, each step
      carries a change flag (a binary stream under its fitted frequency; silence is one flag), and a
      changed message follows as one symbol of the vocabulary of whole messages sent in the fit
      episodes (:func:`vocabulary_bits`). ``on_change_bits_per_episode`` is that total per sender
      episode, beside ``messages_sent_per_episode``.
    """
    levels = channel.alphabet_size
    out: dict[str, float] = {"entropy_bits_per_message": stream_bits(test, fit_table(fit, levels)) / test.shape[0]}
    starts, bits = int((test_previous < 0).all(-1).sum()), 0
    sent_fit, flags_fit = _changes(fit, fit_previous)
    sent, flags = _changes(test, test_previous)
    bits += stream_bits(flags.unsqueeze(-1), fit_table(flags_fit.unsqueeze(-1), 2))
    bits += vocabulary_bits(fit[sent_fit], test[sent], levels)
    out["on_change_bits_per_episode"] = bits / max(starts, 1)
    out["messages_sent_per_episode"] = float(sent.sum()) / max(starts, 1)
    out["steps_per_episode"] = test.shape[0] / max(starts, 1)
    return out


def vocabulary_bits(fit: torch.Tensor, test: torch.Tensor, levels: int) -> int:
    """Bits of ``test`` messages ``(count, n)`` coded as whole words: one ANS stream of indices into the
    vocabulary of ``fit``'s distinct messages (frequencies plus half a count, and an escape), then one
    stream of the escaped messages element by element under the factorized prior fitted on ``fit``."""
    words, counts = torch.unique(fit, dim=0, return_counts=True)
    index = {tuple(w): i for i, w in enumerate(words.tolist())}
    escape = len(index)
    ids = torch.tensor([index.get(tuple(m), escape) for m in test.tolist()], dtype=torch.long)
    table = torch.cat([counts.double(), torch.ones(1, dtype=torch.double)]) + 0.5
    bits = stream_bits(ids.unsqueeze(-1), (table / table.sum()).unsqueeze(0))
    escaped = test[ids == escape]
    if escaped.shape[0]:
        bits += stream_bits(escaped, fit_table(fit, levels))
    return bits


def _changes(messages: torch.Tensor, previous: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """``(sent, flags)``: which messages a send-on-change sender transmits (episode starts and
    changes), and the change flags of the steps that are not an episode start."""
    start = (previous < 0).all(-1)
    changed = (messages != previous).any(-1)
    return start | changed, changed[~start].long()
