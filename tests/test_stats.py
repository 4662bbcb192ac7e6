"""it2exp.stats: the bootstrap CI's coverage on synthetic samples with a known mean, paired
comparisons, determinism and vectorisation."""
from __future__ import annotations

import math

import numpy as np
import pytest

from it2exp import stats

# Coverage study: R independent synthetic samples of n values each (n = 200, the Monte
# Carlo's seeds per cell), one 95 % percentile bootstrap CI (B = 2000, the report's
# settings) per sample. The binomial standard error of the estimated coverage is
# sqrt(0.95 * 0.05 / R) = 0.0069 for R = 1000; we accept [0.92, 0.98], i.e. 0.95 +- 4.3 SE:
# +-3 SE (0.021) for sampling, plus ~0.01 for the percentile method's known O(1/n)
# under-coverage (it uses the ddof=0 spread and normal quantiles; measured with R = 8000:
# 0.945 for normal and 0.940 for exponential samples at n = 200, 0.936 / 0.933 at n = 100).
R, N, B = 1000, 200, stats.DEFAULT_B
LOW, HIGH = 0.92, 0.98


def test_tolerance_is_the_binomial_standard_error():
    se = stats.binomial_se(0.95, R)
    assert se == pytest.approx(0.00689, abs=1e-5)
    assert LOW <= 0.95 - 3 * se and 0.95 + 3 * se <= HIGH


@pytest.mark.parametrize("family", ["normal", "exponential"])
def test_bootstrap_ci_covers_the_known_mean_95_percent(family):
    rng = np.random.default_rng(12345 if family == "normal" else 54321)
    if family == "normal":
        truth = 3.0
        x = truth + 2.0 * rng.standard_normal((R, N))
    else:  # skewed, like IAE/IAU across seeds
        truth = 1.5
        x = rng.exponential(truth, size=(R, N))
    # the report's B for the normal family; B = 500 for the skewed one keeps the test fast
    lo, hi = stats.bootstrap_ci(x, 0.95, B if family == "normal" else 500, seed=7, independent=True)
    assert lo.shape == hi.shape == (R,)
    cov = stats.coverage(lo, hi, truth)
    assert LOW <= cov <= HIGH, f"{family}: coverage {cov:.3f} outside [{LOW}, {HIGH}]"


def test_paired_difference_ci_covers_the_known_difference():
    """Paired samples with a common per-seed effect (as cells on the same seeds): the CI of
    the mean difference covers the known difference ~95 % and is far narrower than an
    unpaired one would be."""
    rng = np.random.default_rng(99)
    reps, n, true_diff = 300, 60, -0.2
    common = rng.standard_normal((reps, n)) * 5.0
    a = 10.0 + common + 0.3 * rng.standard_normal((reps, n))
    b = 10.0 + true_diff + common + 0.3 * rng.standard_normal((reps, n))
    lo, hi = stats.bootstrap_ci(b - a, 0.95, 1000, seed=3, independent=True)
    cov = stats.coverage(lo, hi, true_diff)
    se = stats.binomial_se(0.95, reps)
    assert abs(cov - 0.95) <= 4 * se + 0.01, cov
    one = stats.paired(a[0], b[0])
    assert one["n"] == n and one["diff_low"] <= one["diff"] <= one["diff_high"]
    assert one["diff_high"] - one["diff_low"] < 0.5  # the unpaired spread would be ~2 * 1.96 * 5 * sqrt(2/60)


def test_bootstrap_is_deterministic_and_vectorised():
    rng = np.random.default_rng(0)
    x = rng.gamma(2.0, size=(3, 4, 50))
    lo, hi = stats.bootstrap_ci(x)
    lo2, hi2 = stats.bootstrap_ci(x)
    assert lo.shape == hi.shape == (3, 4)
    assert np.array_equal(lo, lo2) and np.array_equal(hi, hi2)
    # shared indices: each leading element equals its own call with the same seed
    for i in range(3):
        for j in range(4):
            l1, h1 = stats.bootstrap_ci(x[i, j])
            assert l1 == pytest.approx(lo[i, j], rel=1e-12) and h1 == pytest.approx(hi[i, j], rel=1e-12)
    assert np.all(lo < x.mean(-1)) and np.all(x.mean(-1) < hi)
    # independent indices: deterministic too, and not the shared resamples
    a = stats.bootstrap_ci(x, B=64, seed=5, independent=True)
    b = stats.bootstrap_ci(x, B=64, seed=5, independent=True)
    shared = stats.bootstrap_ci(x, B=64, seed=5)
    assert a[0].shape == (3, 4) and np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
    assert not np.array_equal(a[0][1:], shared[0][1:])


def test_describe_drops_nan_and_reports_it():
    d = stats.describe([1.0, 2.0, np.nan, 3.0, 4.0])
    assert d["n"] == 4 and d["n_missing"] == 1
    assert d["mean"] == 2.5 and d["std"] == pytest.approx(np.std([1, 2, 3, 4], ddof=1)) and d["median"] == 2.5
    assert 1.0 <= d["ci_low"] <= 2.5 <= d["ci_high"] <= 4.0
    empty = stats.describe([np.nan])
    assert empty["n"] == 0 and math.isnan(empty["mean"])


def test_paired_wins_ratio_and_dropped_pairs():
    a = np.array([2.0, 2.0, 2.0, 2.0, np.nan])
    b = np.array([1.0, 1.0, 1.0, 3.0, 1.0])
    p = stats.paired(a, b)
    assert p["n"] == 4 and p["n_dropped"] == 1
    assert p["n_wins"] == 3 and p["wins"] == 0.75
    assert p["diff"] == pytest.approx(-0.5) and p["ratio"] == pytest.approx(6 / 8)
    assert 0.0 <= p["wins_low"] <= 0.75 <= p["wins_high"] <= 1.0
    assert p["ratio_low"] <= p["ratio"] <= p["ratio_high"]
    assert p["n_all"] == 5 and p["n_a_failed"] == 1 and p["n_wins_all"] == 4 and p["wins_all"] == 0.8
    both = stats.paired([np.nan, 1.0, 2.0], [np.nan, np.nan, 1.0])  # a failed b: a wins that seed
    assert both["n_all"] == 2 and both["n_wins_all"] == 1 and both["n"] == 1
    with pytest.raises(ValueError):
        stats.paired([1.0], [1.0, 2.0])


def test_wilson_interval_known_values():
    lo, hi = stats.wilson_interval(50, 100)
    assert float(lo) == pytest.approx(0.4038, abs=1e-3) and float(hi) == pytest.approx(0.5962, abs=1e-3)
    lo, hi = stats.wilson_interval(0, 10)
    assert float(lo) == 0.0 and 0.0 < float(hi) < 0.35
    lo, _ = stats.wilson_interval(1, 0)
    assert math.isnan(float(lo))


def test_mean_squared_log_ratio():
    assert stats.mean_squared_log_ratio([2.0, 0.5], [1.0, 1.0]) == pytest.approx(math.log(2) ** 2)
    assert stats.mean_squared_log_ratio([1.0, np.nan], [1.0, 1.0]) == math.inf
    grid = stats.mean_squared_log_ratio(np.ones((3, 4)), np.ones(4), axis=-1)
    assert grid.shape == (3,) and np.all(grid == 0)
