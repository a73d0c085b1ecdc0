"""The variable-length symbol code of the thesis (payload bits).

Integer message ``m = k + 1 >= 1`` maps to the binary digits of ``m`` without the leading one::

    1 -> ''   2 -> '0'   3 -> '1'   4 -> '00'   5 -> '01'   6 -> '10'   7 -> '11'   8 -> '000'

so ``code_length(m) = floor(log2 m)``: small values are cheap. The code is not uniquely decodable
('0' '1' and '01' collide), so a real stream needs framing (:mod:`dcomm.bits.framed`). *Payload bits*
(the thesis's accounting) are the sum of the codeword lengths, message boundaries free.
"""

from __future__ import annotations

import torch
from torch import Tensor


def code_length(m: Tensor) -> Tensor:
    """``floor(log2 m)`` for integer ``m >= 1`` (int64 tensor of the same shape)."""
    m = torch.as_tensor(m)
    if m.dtype.is_floating_point:
        raise TypeError("code_length expects integer messages m = k + 1")
    if m.numel() and m.min() < 1:
        raise ValueError("messages m must be >= 1 (m = k + 1)")
    return torch.floor(torch.log2(m.double())).long()


def codeword(m: int) -> str:
    """The codeword of one message ``m >= 1`` as a string of '0'/'1'."""
    if int(m) < 1:
        raise ValueError(f"message must be >= 1, got {m}")
    return bin(int(m))[3:]


def message_of(word: str) -> int:
    """Inverse of :func:`codeword`."""
    if any(c not in "01" for c in word):
        raise ValueError(f"not a codeword: {word!r}")
    return int("1" + word, 2)


def payload_bits(k: Tensor) -> int:
    """Thesis accounting: total codeword length of symbols ``k`` (``m = k + 1``)."""
    return int(code_length(torch.as_tensor(k).long() + 1).sum())


__all__ = ["code_length", "codeword", "message_of", "payload_bits"]
