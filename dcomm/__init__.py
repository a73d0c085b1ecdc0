"""dcomm: learning discrete, bandwidth-limited communication by backpropagation."""

from dcomm.channels import (
    CHANNELS,
    BernoulliChannel,
    Channel,
    DiscreteChannel,
    GumbelChannel,
    NoneChannel,
    RealChannel,
    SharedNoise,
    Transmission,
    build_channel,
)
from dcomm.bits.symbol_code import code_length, codeword, payload_bits
from dcomm.bits.framed import decode_stream, encode_stream, wire_bits_of
from dcomm.bits.length_bound import expected_code_length, length_penalty

__version__ = "0.1.0"
__all__ = [
    "CHANNELS",
    "BernoulliChannel",
    "Channel",
    "DiscreteChannel",
    "GumbelChannel",
    "NoneChannel",
    "RealChannel",
    "SharedNoise",
    "Transmission",
    "build_channel",
    "code_length",
    "codeword",
    "decode_stream",
    "encode_stream",
    "expected_code_length",
    "length_penalty",
    "payload_bits",
    "wire_bits_of",
]
