"""dcomm: learning discrete, bandwidth-limited communication by backpropagation.

The names below are imported on first use (PEP 562), so ``import dcomm.<module>`` stays light: a
command checks its arguments before torch is imported.
"""

from __future__ import annotations

from dcomm.lazy import lazy_names

__version__ = "0.1.0"
_HOME = {
    **dict.fromkeys(("CHANNELS", "BernoulliChannel", "Channel", "DiscreteChannel", "GumbelChannel", "NoneChannel",
                     "RealChannel", "SharedNoise", "Transmission", "build_channel"), "dcomm.channels"),
    **dict.fromkeys(("code_length", "codeword", "payload_bits"), "dcomm.bits.symbol_code"),
    **dict.fromkeys(("decode_stream", "encode_stream", "wire_bits_of"), "dcomm.bits.framed"),
    **dict.fromkeys(("expected_code_length", "length_penalty"), "dcomm.bits.length_bound"),
}
__all__ = sorted(_HOME)

__getattr__ = lazy_names(__name__, _HOME)
