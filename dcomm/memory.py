"""Keep freed heap memory in the process instead of handing it back to the kernel (glibc only).

By default glibc's ``malloc`` returns a large freed block to the kernel as soon as the free space
at the top of the heap passes its trim threshold (which it sets to twice the largest block it
has seen). Training allocates and frees blocks of a few MB on every step (the grid env's one-hot
planes, the network's activations and gradients), so the next step's fresh tensors page-fault all
of that memory in again, and the grid env's steps are dominated by page faults (measurements:
``docs/performance.md``).

:func:`keep_freed_memory` sets both of glibc's thresholds, ``M_MMAP_THRESHOLD`` (blocks above it
bypass the heap: 32 MiB, glibc's maximum) and ``M_TRIM_THRESHOLD`` (free heap top kept: 1 GiB).
Both, because setting one turns off glibc's adaptive mmap threshold: the trim threshold alone left
every block above 128 KiB to ``mmap``, which made the env step slower than with no setting.
``dcomm`` runs call it once per process. ``DCOMM_KEEP_FREED_MEMORY=0`` turns it off; glibc's own
``MALLOC_MMAP_THRESHOLD_`` / ``MALLOC_TRIM_THRESHOLD_`` variables, when set, are left to rule.
"""

from __future__ import annotations

import ctypes
import os
import platform
from typing import Final, Literal

M_TRIM_THRESHOLD: Final = -1  # glibc's mallopt parameter numbers (malloc.h)
M_MMAP_THRESHOLD: Final = -3
MMAP_THRESHOLD: Final = 32 << 20  # glibc's maximum on 64-bit
TRIM_THRESHOLD: Final = 1 << 30

Outcome = Literal["set", "off", "user", "unsupported", "failed"]
_state: list[Outcome | None] = [None]


def keep_freed_memory() -> Outcome:
    """Set glibc's mmap and trim thresholds for this process (once; later calls repeat the outcome).

    Returns ``"set"``; ``"off"`` when ``DCOMM_KEEP_FREED_MEMORY=0``; ``"user"`` when glibc's own
    threshold variables are set; ``"unsupported"`` off glibc; ``"failed"`` if ``mallopt`` refused.
    """
    if _state[0] is None:
        _state[0] = _apply()
    return _state[0]


def _apply() -> Outcome:
    if os.environ.get("DCOMM_KEEP_FREED_MEMORY", "1").strip().lower() in ("0", "false", "no", "off"):
        return "off"
    if any(os.environ.get(k) for k in ("MALLOC_MMAP_THRESHOLD_", "MALLOC_TRIM_THRESHOLD_")):
        return "user"
    if platform.system() != "Linux" or platform.libc_ver()[0] != "glibc":
        return "unsupported"
    try:
        libc = ctypes.CDLL("libc.so.6")
    except OSError:
        return "unsupported"
    ok = libc.mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD) == 1 and libc.mallopt(M_TRIM_THRESHOLD, TRIM_THRESHOLD) == 1
    return "set" if ok else "failed"


def describe() -> str:
    """One line for benchmark headers: what :func:`keep_freed_memory` did in this process."""
    outcome = _state[0] or "not called"
    if outcome == "set":
        return f"malloc keeps freed memory (mmap threshold {MMAP_THRESHOLD >> 20} MiB, trim {TRIM_THRESHOLD >> 30} GiB)"
    return f"malloc defaults ({outcome})"
