"""dcomm.report.stats: t intervals, ragged curve bands, medians with unreached values, Pareto masks."""

from __future__ import annotations

import math
import statistics

import numpy as np
import pytest
from scipy import stats

from dcomm.report.stats import band, mean_ci, median_or_none, pareto_mask


def test_mean_ci_is_the_student_t_interval():
    s = mean_ci([0.5, 0.7, 0.9])
    assert (s.mean, s.n) == (pytest.approx(0.7), 3)
    assert s.ci == pytest.approx(stats.t.ppf(0.975, 2) * 0.2 / math.sqrt(3))
    one = mean_ci([0.4, float("nan"), None])
    assert (one.mean, one.n) == (0.4, 1) and math.isnan(one.ci)
    assert mean_ci([]).n == 0


def test_band_over_ragged_curves():
    b = band([(np.array([1.0, 2.0, 3.0]), np.array([1.0, 2.0, 3.0])), (np.array([1.0, 2.0]), np.array([3.0, 4.0]))])
    assert b.x.tolist() == [1.0, 2.0, 3.0] and b.mean.tolist() == [2.0, 3.0, 3.0]
    assert b.n.tolist() == [2, 2, 1] and b.alive.tolist() == [2, 2, 1]
    half = stats.t.ppf(0.975, 1) * statistics.stdev([1.0, 3.0]) / math.sqrt(2)
    assert b.hi[0] == pytest.approx(2.0 + half) and math.isnan(b.lo[2])


def test_medians_rank_unreached_above_every_number():
    assert median_or_none([None, 5, 7]) == 7 and median_or_none([4, None]) is None
    assert median_or_none([3, 5]) == 4 and median_or_none([None, None, 5]) is None
    assert median_or_none([]) is None


def test_pareto_mask_keeps_duplicates_on_the_front():
    mask = pareto_mask(np.array([[0.8, 100.0], [0.7, 50.0], [0.6, 60.0], [0.8, 100.0]]), [True, False])
    assert mask.tolist() == [True, True, False, True]
