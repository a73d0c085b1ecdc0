"""Means with Student-t confidence intervals over seeds, ragged curve bands, medians, Pareto fronts."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np
from scipy import stats

CONFIDENCE = 0.95


@dataclass(frozen=True)
class Summary:
    """Mean of ``n`` values and the half-width of its two-sided t interval (NaN when n < 2)."""

    mean: float
    ci: float
    n: int


def mean_ci(values: Sequence[float], confidence: float = CONFIDENCE) -> Summary:
    """``mean +- t_{(1+c)/2, n-1} * s / sqrt(n)`` over the finite values (s: sample std, ddof=1)."""
    x = np.asarray([v for v in values if v is not None and math.isfinite(v)], dtype=float)
    n = len(x)
    if n == 0:
        return Summary(math.nan, math.nan, 0)
    if n == 1:
        return Summary(float(x[0]), math.nan, 1)
    half = float(stats.t.ppf((1 + confidence) / 2, n - 1) * x.std(ddof=1) / math.sqrt(n))
    return Summary(float(x.mean()), half, n)


@dataclass
class Band:
    """A mean curve over runs of unequal length: at each x, over the runs that reached x."""

    x: np.ndarray
    mean: np.ndarray
    lo: np.ndarray  # NaN where fewer than 2 runs remain
    hi: np.ndarray
    n: np.ndarray  # runs with a finite value at each x
    alive: np.ndarray  # runs whose curve reaches x (ended ones drop out; a NaN value does not)


def band(curves: Sequence[tuple[np.ndarray, np.ndarray]], confidence: float = CONFIDENCE) -> Band:
    """Pointwise mean and t-CI over ``(x, y)`` curves; NaN y values are left out at their x."""
    xs = np.unique(np.concatenate([np.asarray(x, dtype=float) for x, _ in curves])) if curves else np.array([])
    table = np.full((len(curves), len(xs)), np.nan)
    for i, (x, y) in enumerate(curves):
        table[i, np.searchsorted(xs, np.asarray(x, dtype=float))] = y
    mean, lo, hi, n = (np.full(len(xs), np.nan) for _ in range(4))
    for j in range(len(xs)):
        s = mean_ci(table[:, j], confidence)
        mean[j], n[j] = s.mean, s.n
        if s.n >= 2:
            lo[j], hi[j] = s.mean - s.ci, s.mean + s.ci
    alive = np.array([sum(len(x) and float(np.max(x)) >= v for x, _ in curves) for v in xs], dtype=int)
    return Band(xs, mean, lo, hi, n.astype(int), alive)


def median_or_none(values: Sequence[Optional[float]]) -> Optional[float]:
    """Median with ``None`` (never reached) ranked above every number; ``None`` if the median is unreached."""
    if not values:
        return None
    ranked = sorted(math.inf if v is None else float(v) for v in values)
    n = len(ranked)
    mid = ranked[n // 2] if n % 2 else (ranked[n // 2 - 1] + ranked[n // 2]) / 2
    return None if math.isinf(mid) else mid


def pareto_mask(points: np.ndarray, maximize: Sequence[bool]) -> np.ndarray:
    """Boolean mask of the non-dominated rows of ``points`` (n, k); duplicates all stay."""
    p = np.asarray(points, dtype=float) * np.where(np.asarray(maximize), -1.0, 1.0)  # all minimized
    keep = np.ones(len(p), dtype=bool)
    for i in range(len(p)):
        dominated = np.all(p <= p[i], axis=1) & np.any(p < p[i], axis=1)
        keep[i] = not dominated.any()
    return keep
