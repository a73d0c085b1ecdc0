"""The variable-length code (codeword, code_length) and the framed Elias-gamma byte stream."""

from __future__ import annotations

import math
import struct
import zlib

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from dcomm.bits.symbol_code import code_length, codeword, message_of, payload_bits
from dcomm.bits.framed import HEADER_BITS, MAGIC, VERSION, decode_stream, encode_stream, wire_bits_of

HEADER = struct.Struct(">2sBIQI")
PREFIX = struct.Struct(">2sBIQ")


def _frame(levels: int, count: int, body: bytes) -> bytes:
    """A stream with a valid CRC built from the documented layout (to reach the body checks)."""
    crc = zlib.crc32(body, zlib.crc32(PREFIX.pack(MAGIC, VERSION, levels, count)))
    return HEADER.pack(MAGIC, VERSION, levels, count, crc) + body


def _gamma_reference(k: list[int]) -> str:
    """Elias-gamma bit string of m = k + 1, built from ``bin`` (independent of the module)."""
    out = []
    for x in k:
        w = bin(x + 1)[3:]
        out.append("0" * len(w) + "1" + w)
    return "".join(out)


symbol_lists = st.integers(2, 64).flatmap(
    lambda M: st.tuples(st.just(M), st.lists(st.integers(0, M - 1), min_size=0, max_size=120))
)


# -- the code table ----------------------------------------------------------------------------
def test_code_table() -> None:
    table = {1: "", 2: "0", 3: "1", 4: "00", 5: "01", 6: "10", 7: "11", 8: "000", 9: "001", 16: "0000"}
    for m, w in table.items():
        assert codeword(m) == w
        assert message_of(w) == m
    with pytest.raises(ValueError):
        codeword(0)
    with pytest.raises(ValueError):
        message_of("012")


def test_code_length_is_floor_log2() -> None:
    m = torch.arange(1, 5001)
    L = code_length(m)
    assert L.dtype == torch.int64
    exact = [int(x).bit_length() - 1 for x in range(1, 5001)]  # integer floor(log2 m)
    assert L.tolist() == exact
    assert L.tolist() == [len(codeword(x)) for x in range(1, 5001)]
    assert L.tolist() == [math.floor(math.log2(x)) for x in range(1, 5001)]


def test_code_length_exact_at_powers_of_two() -> None:
    """No floating-point slip at 2^j - 1, 2^j, 2^j + 1 for every j a u32 level count can reach."""
    ms = sorted({v for j in range(1, 33) for v in (2**j - 1, 2**j, 2**j + 1)})
    assert code_length(torch.tensor(ms)).tolist() == [m.bit_length() - 1 for m in ms]


def test_code_length_rejects_bad_input() -> None:
    with pytest.raises(TypeError):
        code_length(torch.tensor([1.0, 2.0]))
    with pytest.raises(ValueError):
        code_length(torch.tensor([0, 3]))
    assert code_length(torch.tensor([], dtype=torch.int64)).numel() == 0


@given(st.integers(1, 2**62))
def test_message_of_inverts_codeword(m: int) -> None:
    w = codeword(m)
    assert set(w) <= {"0", "1"}
    assert len(w) == m.bit_length() - 1
    assert message_of(w) == m


@given(st.text(alphabet="01", max_size=60))
def test_codeword_inverts_message_of(w: str) -> None:
    assert codeword(message_of(w)) == w


# -- the stream --------------------------------------------------------------------------------
@settings(max_examples=150, deadline=None)
@given(symbol_lists)
def test_stream_round_trip_and_bit_counts(case: tuple[int, list[int]]) -> None:
    M, ks = case
    k = torch.tensor(ks, dtype=torch.int64)
    data = encode_stream(k, M)
    out, levels = decode_stream(data)
    assert levels == M
    assert out.dtype == torch.int64
    assert torch.equal(out, k)
    # payload = thesis accounting, sum of codeword lengths
    payload = sum(len(codeword(x + 1)) for x in ks)
    assert payload_bits(k) == payload
    # wire = header + Elias-gamma body (2 L + 1 bits per element), padded to whole bytes
    n = len(ks)
    assert 8 * len(data) == wire_bits_of(k) == HEADER_BITS + 8 * math.ceil((2 * payload + n) / 8)
    # header fields, and the body is exactly the Elias-gamma string, zero padded
    magic, version, lv, count, _ = HEADER.unpack_from(data)
    assert (magic, version, lv, count) == (MAGIC, VERSION, M, n)
    ref = _gamma_reference(ks)
    body_bits = "".join(f"{b:08b}" for b in data[HEADER.size :])
    assert body_bits == ref + "0" * (len(body_bits) - len(ref))
    assert len(body_bits) - len(ref) < 8


def test_stream_shapes_and_large_levels() -> None:
    torch.manual_seed(0)
    k = torch.randint(0, 16, (5, 7, 3))
    out, _ = decode_stream(encode_stream(k, 16))
    assert torch.equal(out, k.reshape(-1))
    big = 2**32 - 1  # the largest level count a u32 header holds
    k = torch.tensor([0, 1, 2**31, big - 1, 12345], dtype=torch.int64)
    out, levels = decode_stream(encode_stream(k, big))
    assert levels == big and torch.equal(out, k)
    assert payload_bits(k) == sum(int(x + 1).bit_length() - 1 for x in k.tolist())
    k32 = torch.tensor([3, 0, 7], dtype=torch.int32)
    assert torch.equal(decode_stream(encode_stream(k32, 8))[0], k32.long())


def test_empty_stream() -> None:
    k = torch.tensor([], dtype=torch.int64)
    data = encode_stream(k, 4)
    assert len(data) == HEADER.size
    assert payload_bits(k) == 0 and wire_bits_of(k) == HEADER_BITS
    out, levels = decode_stream(data)
    assert out.numel() == 0 and levels == 4


# -- truncation and corruption -----------------------------------------------------------------
def test_truncated_stream_raises() -> None:
    k = torch.tensor([0, 5, 3, 15, 1, 2, 9])
    data = encode_stream(k, 16)
    with pytest.raises(ValueError):
        decode_stream(data[:-1])  # dropped last byte
    for cut in range(len(data)):  # every strict prefix, header cuts included
        with pytest.raises(ValueError):
            decode_stream(data[:cut])
    with pytest.raises(ValueError):
        decode_stream(data + b"\x00")  # extra byte
    empty = encode_stream(torch.tensor([], dtype=torch.int64), 4)
    with pytest.raises(ValueError):
        decode_stream(empty[:-1])


@settings(max_examples=150, deadline=None)
@given(case=symbol_lists, pos=st.integers(0, 10**9))
def test_single_bit_flip_raises(case: tuple[int, list[int]], pos: int) -> None:
    M, ks = case
    data = bytearray(encode_stream(torch.tensor(ks, dtype=torch.int64), M))
    bit = pos % (8 * len(data))
    data[bit // 8] ^= 0x80 >> (bit % 8)
    with pytest.raises(ValueError):
        decode_stream(bytes(data))


def test_every_single_bit_flip_raises() -> None:
    """Exhaustive over one stream, header (magic, version, levels, count, crc) included."""
    data = encode_stream(torch.tensor([0, 1, 2, 3, 7, 6]), 8)
    for bit in range(8 * len(data)):
        c = bytearray(data)
        c[bit // 8] ^= 0x80 >> (bit % 8)
        with pytest.raises(ValueError):
            decode_stream(bytes(c))


def test_body_checks_behind_a_valid_crc() -> None:
    """Streams whose CRC is right but whose content is inconsistent are still rejected."""
    good_bits = _gamma_reference([0, 3, 2])  # '1' '00100' '011'
    body = np.packbits(np.array([int(c) for c in good_bits], dtype=np.uint8)).tobytes()
    assert decode_stream(_frame(4, 3, body))[0].tolist() == [0, 3, 2]
    with pytest.raises(ValueError, match="levels"):
        decode_stream(_frame(3, 3, body))  # symbol 3 >= levels 3
    with pytest.raises(ValueError, match="truncated"):
        decode_stream(_frame(4, 4, body))  # one element more than the body holds
    with pytest.raises(ValueError, match="trailing"):
        decode_stream(_frame(4, 2, body))  # one element fewer: leftover data
    with pytest.raises(ValueError, match="trailing"):
        decode_stream(_frame(4, 3, body + b"\x00"))  # a whole spare byte of padding
    with pytest.raises(ValueError, match="truncated"):
        decode_stream(_frame(4, 2**40, body))  # absurd count: no huge allocation
    bad_pad = bytearray(body)
    bad_pad[-1] |= 0x01  # a one in the padding
    with pytest.raises(ValueError):
        decode_stream(_frame(4, 3, bytes(bad_pad)))
    with pytest.raises(ValueError, match="magic"):
        decode_stream(b"XY" + _frame(4, 3, body)[2:])


def test_encode_rejects_bad_symbols() -> None:
    with pytest.raises(ValueError):
        encode_stream(torch.tensor([0, 4]), 4)
    with pytest.raises(ValueError):
        encode_stream(torch.tensor([-1, 0]), 4)
    with pytest.raises(TypeError):
        encode_stream(torch.tensor([0.0, 1.0]), 4)
    with pytest.raises(TypeError):
        encode_stream(torch.tensor([1.0]).double(), 4)


LEVELS_ERROR = r"^levels must be an integer in 2\.\.4294967295 \(2 <= levels < 2\*\*32\), got "


@pytest.mark.parametrize("levels", [1, 0, -3, 2**32, 2**40, True, False, 4.0, 2.5, np.bool_(True), "4", None])
def test_encode_rejects_levels_outside_2_to_2_pow_32(levels) -> None:
    for k in (torch.tensor([0]), torch.tensor([], dtype=torch.int64)):  # checked before the symbols
        with pytest.raises(ValueError, match=LEVELS_ERROR) as exc:
            encode_stream(k, levels)
        assert "\n" not in str(exc.value)


def test_levels_at_the_ends_of_the_range_round_trip() -> None:
    assert HEADER.size == 19 and HEADER_BITS == 152
    top = 2**32 - 1
    for levels, ks in ((2, [0, 1, 1, 0]), (top, [0, top - 1, 2**31])):
        data = encode_stream(torch.tensor(ks, dtype=torch.int64), levels)
        out, lv = decode_stream(data)
        assert lv == levels and out.tolist() == ks and type(lv) is int
        assert HEADER.unpack_from(data)[2] == levels
    # numpy integers are integers; the bytes equal those of the Python int
    assert encode_stream(torch.tensor([3, 1]), np.int64(8)) == encode_stream(torch.tensor([3, 1]), 8)


def test_stream_bytes_are_unchanged() -> None:
    """The bytes of a stream are those the encoder wrote before the levels check (same format)."""
    k = torch.tensor([0, 1, 2, 3, 7, 6])
    data = encode_stream(k, 8)
    assert data.hex() == "444302000000080000000000000006d6d6902fa64107"
    assert decode_stream(bytes.fromhex("444302000000080000000000000006d6d6902fa64107"))[0].tolist() == k.tolist()
