"""The bits of an RL task's messages beyond the channel's payload (the names of ``docs/bits.md``), shared by
the grid and the VMAS task: the framed stream and whole-message Huffman codes (:func:`message_code_bits`),
the entropy-coded stream and send on change (:func:`entropy_bits`), all fitted on held-out episodes'
messages and measured on others, every stream encoded, decoded and checked.

Messages are rows ``(messages, n)`` of symbols, one per sender and step; ``previous`` holds each one's
predecessor from the same sender in the same episode (a ``-1`` row at an episode's first step), so each
sender's episode is coded on its own, whatever the team's size.
"""

from __future__ import annotations

from typing import Optional

import torch

from dcomm.bits.ans import stream_bits
from dcomm.bits.huffman import MessageCodebook
from dcomm.bits.priors import fit_table
from dcomm.channels import Channel


def predecessors(symbols: torch.Tensor) -> torch.Tensor:
    """``(..., T, A, n)`` symbols of ``T`` steps of one episode per leading index -> each message's predecessor
    from the same sender, ``-1`` rows at ``t = 0``."""
    before = torch.full_like(symbols, -1)
    before[..., 1:, :, :] = symbols[..., :-1, :, :]
    return before


def message_code_bits(channel: Channel, fit: torch.Tensor, test: torch.Tensor,
                      fit_previous: Optional[torch.Tensor] = None,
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


__all__ = ["entropy_bits", "message_code_bits", "predecessors", "vocabulary_bits"]
