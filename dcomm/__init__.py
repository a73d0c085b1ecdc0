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
from dcomm.coding import code_length, codeword, decode_stream, encode_stream, payload_bits, wire_bits_of
from dcomm.penalty import expected_code_length, length_penalty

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
