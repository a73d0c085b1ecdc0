"""Per-message frames: one message of one sender in one time slot, with a check, for a lossy link.

A frame is::

    slot u8 | body | crc16 (CRC-16/CCITT of slot and body, big-endian)

where ``body`` is :meth:`Channel.compress_message` of the message (the Elias-gamma codes of its
symbols, or its 32-bit floats). ``slot`` is the sender's step modulo 256, so a receiver decodes a
late frame with the dither of the step it was sent in. Every frame is decoded on its own: the
transport keeps frame boundaries (one frame per time slot and link), so a corrupt frame costs that
one message and never the ones after it.

A receiver reads a frame that is missing (empty), fails its check, or does not decode to a message
of the expected size as *erased*: that receiver's input from the sender is zeros, exactly what it
reads from a missing sender (:meth:`dcomm.rl.comm.Topology.route`).
"""

from __future__ import annotations

import binascii
from typing import TYPE_CHECKING, Final, Optional

import torch
from torch import Tensor

from dcomm.channels import Channel

if TYPE_CHECKING:
    from dcomm.link.faults import LinkFaults

HEADER_BYTES: Final = 1  # the slot
CHECK_BYTES: Final = 2  # the CRC-16
OVERHEAD_BYTES: Final = HEADER_BYTES + CHECK_BYTES
SLOTS: Final = 256


def crc16(data: bytes) -> int:
    """CRC-16/CCITT (polynomial 0x1021, initial value 0xFFFF) of ``data``."""
    return binascii.crc_hqx(data, 0xFFFF)


def pack(channel: Channel, step: int, sent: Tensor) -> bytes:
    """The frame of message ``sent`` ``(n,)`` (symbols or values) sent at ``step``."""
    head = bytes((step % SLOTS,)) + channel.compress_message(sent)
    return head + crc16(head).to_bytes(CHECK_BYTES, "big")


def pack_many(channel: Channel, step: int, sent: Tensor) -> list[bytes]:
    """:func:`pack` of each row of ``sent`` ``(R, n)``, the bodies computed at once."""
    slot = bytes((step % SLOTS,))
    heads = [slot + body for body in channel.compress_messages(sent)]
    return [head + crc16(head).to_bytes(CHECK_BYTES, "big") for head in heads]


def arrives(channel: Channel, sent: Tensor, faults: "LinkFaults") -> Tensor:
    """Which of the messages ``sent`` ``(R, n)`` reach the receiver intact, ``(R,)`` bool: each is packed
    into its frame and put through ``faults`` (:meth:`~dcomm.link.faults.LinkFaults.corrupt`); a frame that
    arrives changed counts as erased, as its check would say (training does not keep the rare
    corruption a CRC-16 misses)."""
    frames = pack_many(channel, 0, sent.detach().reshape(sent.shape[0], -1))
    return torch.tensor([a == b for a, b in zip(faults.corrupt(frames), frames)], dtype=torch.bool)


def body_bytes(frame: bytes) -> int:
    """Bytes of the message code in ``frame`` (what :func:`pack` adds: :data:`OVERHEAD_BYTES`)."""
    return len(frame) - OVERHEAD_BYTES


def unpack(channel: Channel, frame: bytes, n: int, step: int) -> Optional[tuple[int, Tensor]]:
    """``(sent_step, message)`` of a frame received at ``step`` (``n`` elements), or None: erased.

    ``sent_step`` is the latest step ``<= step`` whose slot is the frame's (a frame from before step 0
    is erased).
    """
    if len(frame) < OVERHEAD_BYTES:
        return None
    head, check = frame[:-CHECK_BYTES], int.from_bytes(frame[-CHECK_BYTES:], "big")
    if crc16(head) != check:
        return None
    try:
        message = channel.decompress_message(head[HEADER_BYTES:], n)
    except ValueError:  # a corruption the check missed
        return None
    sent_step = step - (step - head[0]) % SLOTS
    return None if sent_step < 0 else (sent_step, message)


__all__ = ["CHECK_BYTES", "HEADER_BYTES", "OVERHEAD_BYTES", "arrives", "body_bytes", "crc16", "pack", "pack_many",
           "unpack"]
