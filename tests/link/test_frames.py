"""Per-message frames (``dcomm.link.frames``) on every registered channel: the receiver rebuilds the sender's
value bit for bit from the bytes and the link's noise; every single-bit error is caught; slots date late frames."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from dcomm.channels import CHANNELS
from dcomm.channels.noise import SharedNoise
from dcomm.bits.framed import encode_bodies, encode_body
from dcomm.link.frames import OVERHEAD_BYTES, body_bytes, crc16, pack, pack_many, unpack

N = 6


def make(name: str):
    return CHANNELS.build(CHANNELS[name].config())


def use(ch, rows: int = 32, step: int = 7, seed: int = 0):
    """One use of ``ch`` with its link noise for ``step``: (transmission, noise)."""
    torch.manual_seed(seed)
    u = ch.unit_to_input(torch.rand(rows, N))
    eps = ch.link_noise((rows, N), SharedNoise(11), step)
    return (ch(u) if eps is None else ch(u, eps=eps)), eps


@pytest.mark.parametrize("name", CHANNELS.names())
def test_receiver_rebuilds_the_senders_value_from_frame_bytes_and_seed(name):
    ch = make(name)
    t, eps = use(ch)
    frames = pack_many(ch, 7, t.sent)
    assert frames == [pack(ch, 7, row) for row in t.sent]
    got = [unpack(ch, f, N, 7) for f in frames]
    assert all(g is not None and g[0] == 7 for g in got)
    messages = torch.stack([g[1] for g in got])
    assert torch.equal(messages.to(t.sent.dtype), t.sent.detach())
    # the receiver draws the link's noise again from the shared seed, never from the frame
    again = ch.link_noise((32, N), SharedNoise(11), 7)
    assert (again is None) == (eps is None) and (again is None or torch.equal(again, eps))
    assert torch.equal(ch.receive(messages, again), t.value.detach())
    assert all(body_bytes(f) == len(ch.compress_message(row)) for f, row in zip(frames, t.sent))


def test_symbol_frames_carry_the_elias_gamma_codes_byte_padded():
    ch = CHANNELS.build(CHANNELS["discrete"].config(levels=16))
    k = torch.tensor([[0, 1, 15, 3, 0, 7]])
    gamma = sum(2 * int(np.floor(np.log2(m))) + 1 for m in (k[0] + 1).tolist())
    frame = pack(ch, 0, k[0])
    assert len(frame) == OVERHEAD_BYTES + (gamma + 7) // 8
    rng = np.random.default_rng(0)
    for levels in (2, 3, 16, 1000):
        rows = rng.integers(0, levels, size=(300, 5))
        assert encode_bodies(rows, levels) == [encode_body(r, levels) for r in rows]


@pytest.mark.parametrize("name", ["discrete", "bernoulli", "real"])
def test_every_single_bit_error_and_truncation_erases_the_frame(name):
    ch = make(name)
    t, _ = use(ch, rows=4)
    for frame in pack_many(ch, 3, t.sent):
        bits = np.unpackbits(np.frombuffer(frame, np.uint8))
        for i in range(bits.size):
            bad = bits.copy()
            bad[i] ^= 1
            assert unpack(ch, np.packbits(bad).tobytes(), N, 3) is None
        for cut in range(len(frame)):
            assert unpack(ch, frame[:cut], N, 3) is None
    assert unpack(ch, b"", N, 3) is None


def test_slots_date_late_frames_and_frames_from_before_the_start_are_erased():
    ch = make("discrete")
    t, _ = use(ch, rows=1)
    row = t.sent[0]
    assert unpack(ch, pack(ch, 5, row), N, 6)[0] == 5  # one slot late
    assert unpack(ch, pack(ch, 300, row), N, 301)[0] == 300  # slots wrap at 256
    assert unpack(ch, pack(ch, 255, row), N, 2) is None  # would be step -1
    # a message of another length, with a valid check, is erased too
    head = bytes((4,)) + ch.compress_message(row[:3])
    assert unpack(ch, head + crc16(head).to_bytes(2, "big"), N, 4) is None
