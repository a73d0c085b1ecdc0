"""The bits each sender spends in the VMAS task's evaluation episodes, per message (one sender's message of one
step) and per sender episode, in the vocabulary of ``docs/bits.md``, for a team of any size.

:func:`sender_bits` reads an evaluation rollout ``(N, T)`` of ``A`` agents, each env's first episode only:

* ``payload_bits_per_episode``, ``framed_bits_per_episode``: a sender's payload bits summed over its episode,
  and the channel's framed stream of all first-episode messages per sender episode;
* ``receivers_per_message``: how many agents hear each message (a message is counted once, however many hear
  it: one broadcast; over point-to-point links multiply by this);
* channels that send symbols, with a held-out rollout to fit the codes on (:mod:`dcomm.rl.message_bits`):
  ``huffman_bits_per_message``, ``huffman_repeat_bits_per_message``, ``entropy_bits_per_message`` and send on
  change, ``on_change_bits_per_episode`` (each sender's episode coded on its own, as in the grid), with
  ``messages_sent_per_episode``.

Every agent's message counts, whether anyone hears it or not, as in ``payload_bits_per_message``.
"""

from __future__ import annotations

from typing import Any, Optional

import torch
from tensordict import TensorDictBase

from dcomm.channels import Channel
from dcomm.rl.keys import MESSAGE, MSG_BITS, MSG_SYMBOLS
from dcomm.rl.message_bits import entropy_bits, message_code_bits, predecessors


def first_episode(td: TensorDictBase) -> torch.Tensor:
    """``(N, T)`` bool: the steps of each env's first episode in a rollout that ran on past the ends."""
    done = td.get(("next", "done"))[..., 0].long()
    return (done.cumsum(-1) - done) == 0


def sent_messages(td: TensorDictBase, policy: Any) -> torch.Tensor:
    """``(N, T, A, n)``: the symbols sent (channels with symbols), else the channel's sent values."""
    if MSG_SYMBOLS in td.keys(True, True):
        return td.get(MSG_SYMBOLS)
    return policy.channel(policy.comm.codec.encode(td.get(MESSAGE))[0]).value  # real values; none sends nothing


def receivers_per_message(topology: Any) -> float:
    """Mean count of receivers that hear each agent's message."""
    if topology.dynamic:
        return float(topology.fan_in)
    return float((topology.senders >= 0).sum()) / topology.agents


def _rows(sent: torch.Tensor, first: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """First-episode messages ``(messages, n)`` and their predecessors, in (env, step, agent) order."""
    previous = predecessors(sent)
    return sent[first].reshape(-1, sent.shape[-1]), previous[first].reshape(-1, sent.shape[-1])


def sender_bits(td: TensorDictBase, policy: Any, fit: Optional[TensorDictBase] = None) -> dict[str, float]:
    """Bits per sender of the rollout ``td`` ``(N, T)`` of ``policy``'s team (module docstring); ``fit``: a
    held-out rollout of the same policy that the codes are fitted on (channels with symbols)."""
    channel: Channel = policy.channel
    first = first_episode(td)
    agents = policy.comm.topology.agents
    episodes = td.batch_size[0] * agents  # sender episodes
    payload = (td.get(MSG_BITS).float() * first.unsqueeze(-1)).sum()
    sent = sent_messages(td, policy)
    out = {"payload_bits_per_episode": float(payload) / episodes,
           "framed_bits_per_episode": channel.wire_bits(sent[first]) / episodes,
           "receivers_per_message": receivers_per_message(policy.comm.topology)}
    if fit is None or channel.alphabet_size is None or MSG_SYMBOLS not in td.keys(True, True):
        return out
    test, test_prev = _rows(sent.reshape(*first.shape, agents, -1), first)
    fit_rows, fit_prev = _rows(sent_messages(fit, policy), first_episode(fit))
    codes = message_code_bits(channel, fit_rows, test, fit_prev, test_prev)
    codes.pop("framed_bits_per_message")  # the task's own, over every step of the rollout
    return {**out, **codes, **entropy_bits(channel, fit_rows, test, fit_prev, test_prev)}


__all__ = ["first_episode", "receivers_per_message", "sender_bits", "sent_messages"]
