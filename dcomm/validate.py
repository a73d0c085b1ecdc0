"""Checks of config values, written once: each raises ``ValueError`` with one line that names the
key (``env.size must be an integer >= 2, got 1``) and returns the value. Bools are never integers
or numbers. Imports nothing heavy: ``dcomm`` runs these checks before torch is loaded."""

from __future__ import annotations

import math
from typing import Any, Iterable, Optional, TypeVar

T = TypeVar("T")


def _bound(value: float) -> str:
    return f"{value:g}" if isinstance(value, float) else str(value)


def integer(key: str, value: Any, low: int = 0, high: Optional[int] = None, *, null: bool = False) -> Any:
    """``value`` if it is an int in ``low..high`` (``high`` None: no upper bound; ``null``: None passes too)."""
    if null and value is None:
        return value
    if isinstance(value, bool) or not isinstance(value, int) or value < low or (high is not None and value > high):
        what = f"an integer >= {low}" if high is None else f"an integer in {low}..{high}"
        raise ValueError(f"{key} must be {'null or ' if null else ''}{what}, got {value!r}")
    return value


def number(key: str, value: Any, low: Optional[float] = None, high: Optional[float] = None, *,
           low_open: bool = False, high_open: bool = False) -> float:
    """``float(value)`` if it is a finite int or float within the bounds (``low_open``: ``> low``,
    else ``>= low``; ``high_open``: ``< high``, else ``<= high``; None: unbounded)."""
    ok = not isinstance(value, bool) and isinstance(value, (int, float)) and math.isfinite(value)
    if ok and low is not None:
        ok = value > low if low_open else value >= low
    if ok and high is not None:
        ok = value < high if high_open else value <= high
    if not ok:
        if low is not None and high is not None:
            what = f"lie in {'(' if low_open else '['}{_bound(low)}, {_bound(high)}{')' if high_open else ']'}"
        elif low is not None:
            what = f"be a finite float {'>' if low_open else '>='} {_bound(low)}"
        elif high is not None:
            what = f"be a finite float {'<' if high_open else '<='} {_bound(high)}"
        else:
            what = "be a finite float"
        raise ValueError(f"{key} must {what}, got {value!r}")
    return float(value)


def integers(key: str, value: Any, low: int = 0, *, length: Optional[int] = None,
             also: Iterable[int] = ()) -> list[int]:
    """``list(value)`` if it is a list (or tuple) of ints each ``>= low`` or one of ``also``
    (``length``: exactly that many)."""
    also = tuple(also)
    ok = isinstance(value, (list, tuple)) and (length is None or len(value) == length) and all(
        not isinstance(v, bool) and isinstance(v, int) and (v >= low or v in also) for v in value)
    if not ok:
        what = f"a list of {length} integers" if length is not None else "a list of integers"
        extra = f" or {' or '.join(map(str, also))}" if also else ""
        raise ValueError(f"{key} must be {what}, each >= {low}{extra}, got {value!r}")
    return list(value)


def probability(key: str, value: Any) -> float:
    """``float(value)`` if it is a finite number in ``[0, 1]``."""
    return number(key, value, 0, 1)


def one_of(key: str, value: T, options: Iterable[Any], *, null: bool = False) -> T:
    """``value`` if it is one of ``options`` (``null``: or None)."""
    options = tuple(options)
    if not (null and value is None) and value not in options:
        raise ValueError(f"{key} must be {'null or ' if null else ''}one of {', '.join(map(str, options))}; got {value!r}")
    return value


__all__ = ["integer", "integers", "number", "one_of", "probability"]
