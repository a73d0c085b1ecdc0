"""Bits: every way dcomm counts and codes what crosses a channel.

- :mod:`~dcomm.bits.symbol_code`: the thesis's variable-length code (payload bits);
- :mod:`~dcomm.bits.framed`: the framed stream that carries it (Elias-gamma, header, CRC);
- :mod:`~dcomm.bits.huffman`: whole-message Huffman codes;
- :mod:`~dcomm.bits.ans`: entropy coding under a prior (the coder behind an interface);
- :mod:`~dcomm.bits.priors`: the learned priors the coder and the rate term use;
- :mod:`~dcomm.bits.length_bound`: the length penalty and the exact expected code length.

Nothing here imports a task, a model or a channel class.
"""
