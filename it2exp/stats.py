"""Statistics for the Monte Carlo and calibration reports, on `scipy.stats`.

Samples lie along the last axis; any leading axes are independent batches (cells,
metrics, synthetic repetitions).

* `bootstrap_ci`: the percentile bootstrap confidence interval of the mean
  (`scipy.stats.bootstrap(..., method="percentile")`) at `level`, default 95 %,
  B = 2000 resamples, fixed RNG seed, so a report regenerated from the same runs is
  byte-identical. By default the leading elements share their resamples (scipy draws one
  (B, n) index matrix for the batch), so samples on the same seeds stay paired;
  `independent=True` resamples each leading element on its own (what a coverage study of
  independent repetitions needs).
* `describe`: n, mean, std (ddof = 1), median and the bootstrap CI of the mean.
* `paired`: b − a on the same seeds: the mean difference and the ratio of means, each with
  its paired percentile bootstrap CI (`paired=True`, the same resamples of the pairs for
  both), and the share of seeds where b is lower ("wins" when lower is better, as for IAE
  and IAU) with its Wilson interval; also that share over every seed where at least one
  side has a value, a missing value (a diverged run) losing.
* `wilson_interval`: `scipy.stats.binomtest(k, n).proportion_ci(method="wilson")`.

Missing values (NaN: a diverged run) are not imputed: `describe` drops them, `paired`
drops seeds where either side is NaN from its means, differences and `wins` (and counts
them), and only `wins_all` scores them (a run that diverged loses to one that did not).
A bootstrap needs two values at least: with fewer the CI is NaN.
"""
from __future__ import annotations

import math
from typing import Optional

import numpy as np
from scipy.stats import binomtest, bootstrap

DEFAULT_B = 2000
DEFAULT_LEVEL = 0.95
DEFAULT_SEED = 20240601  # fixed: bootstrap resamples are part of the report's determinism


def _check_level(level: float) -> None:
    if not 0.0 < level < 1.0:
        raise ValueError(f"level must be in (0, 1), got {level}")


def _mean(x, axis=-1):
    return np.mean(x, axis=axis)


def _percentile_ci(data, statistic, level: float, B: int, rng, paired: bool = False):
    """(low, high) of scipy's percentile bootstrap of `statistic` over the tuple `data`."""
    ci = bootstrap(data, statistic, n_resamples=B, confidence_level=level, method="percentile",
                   paired=paired, vectorized=True, axis=-1, rng=rng).confidence_interval
    return ci.low, ci.high


def bootstrap_ci(x, level: float = DEFAULT_LEVEL, B: int = DEFAULT_B, seed=DEFAULT_SEED, *,
                 independent: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Percentile bootstrap CI of the mean of x (..., n).

    Parameters
    ----------
    x : array_like, shape (..., n)
        Samples along the last axis; leading axes are batches.
    level : float
        Confidence level in (0, 1).
    B : int
        Bootstrap resamples.
    seed : int or numpy.random.Generator
        The resampling RNG (an int gives a fixed stream).
    independent : bool
        Resample each leading element with its own indices (drawn in turn from one stream)
        instead of sharing one index matrix across the batch.

    Returns
    -------
    (numpy.ndarray, numpy.ndarray)
        The lower and upper bounds, each of shape x.shape[:-1].
    """
    _check_level(level)
    x = np.asarray(x, dtype=float)
    rng = np.random.default_rng(seed)
    if not independent or x.ndim == 1:
        return _percentile_ci((x,), _mean, level, B, rng)
    rows = [_percentile_ci((row,), _mean, level, B, rng) for row in x.reshape(-1, x.shape[-1])]
    lo, hi = (np.array(v).reshape(x.shape[:-1]) for v in zip(*rows))
    return lo, hi


def _finite(x) -> np.ndarray:
    x = np.asarray(x, dtype=float).ravel()
    return x[np.isfinite(x)]


def describe(x, level: float = DEFAULT_LEVEL, B: int = DEFAULT_B, seed=DEFAULT_SEED) -> dict:
    """Summary of the finite values of x.

    Returns
    -------
    dict
        n (finite values used), n_missing, mean, std (ddof=1), median, and ci_low, ci_high
        (the bootstrap CI of the mean; NaN with fewer than two values).
    """
    raw = np.asarray(x, dtype=float).ravel()
    v = _finite(raw)
    out = {"n": int(v.size), "n_missing": int(raw.size - v.size)}
    if v.size == 0:
        return {**out, "mean": math.nan, "std": math.nan, "median": math.nan, "ci_low": math.nan,
                "ci_high": math.nan}
    lo, hi = bootstrap_ci(v, level, B, seed) if v.size > 1 else (math.nan, math.nan)
    return {**out, "mean": float(v.mean()), "std": float(v.std(ddof=1)) if v.size > 1 else math.nan,
            "median": float(np.median(v)), "ci_low": float(lo), "ci_high": float(hi)}


def wilson_interval(k: int, n: int, level: float = DEFAULT_LEVEL) -> tuple[float, float]:
    """Wilson score interval of the proportion k/n (NaN, NaN when n = 0)."""
    _check_level(level)
    if n <= 0:
        return math.nan, math.nan
    ci = binomtest(int(k), int(n)).proportion_ci(confidence_level=level, method="wilson")
    return float(ci.low), float(ci.high)


def _diff_of_means(a, b, axis=-1):
    return np.mean(b, axis=axis) - np.mean(a, axis=axis)


def _ratio_of_means(a, b, axis=-1):
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.mean(b, axis=axis) / np.mean(a, axis=axis)


def paired(a, b, level: float = DEFAULT_LEVEL, B: int = DEFAULT_B, seed=DEFAULT_SEED,
           ties: float = 0.0) -> dict:
    """Compare b against a on the same seeds (1-D, index i = seed i on both sides).

    Returns
    -------
    dict
        n (pairs with both values finite), n_dropped, mean_a, mean_b, diff (mean of b − a)
        with diff_low/diff_high, ratio (mean b / mean a) with ratio_low/ratio_high (paired
        percentile bootstrap, the same resamples for both), wins (share of pairs with
        b < a − ties, i.e. b better when lower is better) with its Wilson interval
        wins_low/wins_high, and the count n_wins. Over the seeds where at least one side is
        finite (n_all; a NaN is a failed run): n_a_failed, n_b_failed, and wins_all (b finite
        and a failed, or both finite and b lower) with wins_all_low/wins_all_high.
    """
    a = np.asarray(a, dtype=float).ravel()
    b = np.asarray(b, dtype=float).ravel()
    if a.shape != b.shape:
        raise ValueError(f"paired samples need the same length, got {a.size} and {b.size}")
    fa, fb = np.isfinite(a), np.isfinite(b)
    n_all = int((fa | fb).sum())
    k_all = int(np.sum(fb & ~fa) + np.sum(fa & fb & (b < a - ties)))
    lo_all, hi_all = wilson_interval(k_all, n_all, level)
    keep = fa & fb
    a, b = a[keep], b[keep]
    n = int(a.size)
    out = {"n": n, "n_dropped": int(keep.size - n), "n_all": n_all, "n_a_failed": int(np.sum(~fa)),
           "n_b_failed": int(np.sum(~fb)), "n_wins_all": k_all,
           "wins_all": k_all / n_all if n_all else math.nan, "wins_all_low": lo_all,
           "wins_all_high": hi_all}
    nan = math.nan
    if n == 0:
        return {**out, "mean_a": nan, "mean_b": nan, "diff": nan, "diff_low": nan, "diff_high": nan,
                "ratio": nan, "ratio_low": nan, "ratio_high": nan, "wins": nan, "wins_low": nan,
                "wins_high": nan, "n_wins": 0}
    if n > 1:  # one seed stream per statistic, so both see the same resamples of the pairs
        d_lo, d_hi = _percentile_ci((a, b), _diff_of_means, level, B, np.random.default_rng(seed), paired=True)
        r_lo, r_hi = _percentile_ci((a, b), _ratio_of_means, level, B, np.random.default_rng(seed), paired=True)
    else:
        d_lo = d_hi = r_lo = r_hi = nan
    n_wins = int(np.sum(b < a - ties))
    w_lo, w_hi = wilson_interval(n_wins, n, level)
    return {**out, "mean_a": float(a.mean()), "mean_b": float(b.mean()), "diff": float((b - a).mean()),
            "diff_low": float(d_lo), "diff_high": float(d_hi),
            "ratio": float(b.mean() / a.mean()) if a.mean() != 0 else nan,
            "ratio_low": float(r_lo), "ratio_high": float(r_hi), "wins": n_wins / n, "wins_low": w_lo,
            "wins_high": w_hi, "n_wins": n_wins}


def coverage(lower, upper, truth) -> float:
    """Share of intervals [lower, upper] that contain `truth` (arrays broadcast)."""
    lower, upper = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    return float(np.mean((lower <= truth) & (truth <= upper)))


def binomial_se(p: float, n: int) -> float:
    """Standard error of an estimated proportion p over n independent trials."""
    return math.sqrt(p * (1.0 - p) / n)


def mean_squared_log_ratio(ours, paper, axis: Optional[int] = None) -> np.ndarray:
    """mean((log(ours / paper))^2); inf where any value is non-positive or not finite."""
    ours = np.asarray(ours, dtype=float)
    paper = np.asarray(paper, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.log(ours / paper) ** 2
    r = np.where(np.isfinite(r), r, np.inf)
    return np.mean(r, axis=axis)


__all__ = [
    "DEFAULT_B", "DEFAULT_LEVEL", "DEFAULT_SEED", "bootstrap_ci", "describe", "wilson_interval",
    "paired", "coverage", "binomial_se", "mean_squared_log_ratio",
]
