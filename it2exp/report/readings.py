"""The readings of Table 1 the calibration tries without simulating, and its qualitative features.

What each reading and feature is: docs/report-beyond.md, "The readings".
"""
from __future__ import annotations

from typing import Dict, Sequence

import numpy as np
from scipy.integrate import cumulative_trapezoid

METRICS = ("integral", "mean", "rms", "sum")
FEATURES = {"a": "all 12 orderings type-2 < type-1", "b": "IAE₂ > IAE₁ in every row",
            "c": "IAU₁/IAU₂ within 10 % of 2.0 in every row", "d": "case 3's type-1 IAE₂ the largest IAE"}


def _index(t: np.ndarray, times: Sequence[float]) -> np.ndarray:
    """The grid index of each time, refused (ValueError) when it is not a grid point."""
    times = np.asarray(times, dtype=float)
    i = np.clip(np.searchsorted(t, times - 1e-9), 0, len(t) - 1)
    if np.any(np.abs(t[i] - times) > 1e-9):
        raise ValueError(f"window ends {times[np.abs(t[i] - times) > 1e-9]} are not points of the trace's grid")
    return i


def window_readings(t: np.ndarray, v: np.ndarray, starts: Sequence[float], ends: Sequence[float]
                    ) -> Dict[str, np.ndarray]:
    """reading -> (len(starts), len(ends), m) of v (N, m) on t (N,); NaN where end ≤ start."""
    i0, i1 = _index(t, starts)[:, None], _index(t, ends)[None, :]
    length = np.asarray(ends, dtype=float)[None, :, None] - np.asarray(starts, dtype=float)[:, None, None]
    length = np.where(length > 0, length, np.nan)  # an empty window reads NaN
    first, second = (cumulative_trapezoid(w, t, axis=0, initial=0.0) for w in (v, v ** 2))
    total = np.concatenate([np.zeros((1, v.shape[1])), np.cumsum(v, axis=0)])  # total[k] = sum of v_j, j < k
    integral = np.where(np.isnan(length), np.nan, first[i1] - first[i0])
    return {"integral": integral, "mean": integral / length, "rms": np.sqrt((second[i1] - second[i0]) / length),
            "sum": np.where(np.isnan(length), np.nan, total[i1 + 1] - total[i0])}


def features(numbers: np.ndarray) -> Dict[str, np.ndarray]:
    """feature key -> bool (...,) of tables (..., 6, 4): rows case 1 type-1, case 1 type-2, ..., case 3
    type-2; columns IAE_1, IAE_2, IAU_1, IAU_2."""
    x = np.asarray(numbers, dtype=float)
    type1, type2 = x[..., 0::2, :], x[..., 1::2, :]
    iae = x[..., :, :2].reshape(x.shape[:-2] + (12,))
    with np.errstate(invalid="ignore", divide="ignore"):  # inf / inf: a diverged run, no feature
        ratio = x[..., :, 2] / x[..., :, 3]
    return {"a": np.all(type2 < type1, axis=(-2, -1)),
            "b": np.all(x[..., :, 1] > x[..., :, 0], axis=-1),
            "c": np.all(np.abs(ratio / 2.0 - 1.0) <= 0.1, axis=-1),
            "d": np.argmax(iae, axis=-1) == 4 * 2 + 1}  # row 4 (case 3 type-1), column IAE_2
