"""Performance criteria of Sec. 5.4, computed from traces.

IAE_i = ∫₀ᵀ |y_i − y_mi| dt and IAU_i = ∫₀ᵀ |u_i| dt (trapezoid rule on the simulation
grid: the compiled loop integrates them at every step, whatever sim.record_every records;
from the recorded traces only where no integrals are given), their time averages (÷T: the paper does not say which Table 1 reports, errata 8),
the RMS error, and the largest |e_i| over the last 5 s (or the whole run if shorter).
"""
from __future__ import annotations

import numpy as np


def _integral(values: np.ndarray, t: np.ndarray) -> np.ndarray:
    """∫ values dt along axis −2 (time) of (..., T, m), trapezoid rule."""
    return np.trapezoid(values, t, axis=-2)


def tracking_metrics(t: np.ndarray, y: np.ndarray, y_ref: np.ndarray, u: np.ndarray,
                     window: float = 5.0, integrals=None) -> dict[str, np.ndarray]:
    """Metrics of traces y, u (..., T, m) against y_ref (T, m) on the grid t (T,);
    integrals: (IAE, IAU) (..., m) integrated at the simulation step (it2exp.sim.Result),
    used instead of those of the recorded grid."""
    horizon = t[-1] - t[0]
    error = y - y_ref
    if integrals is None:
        iae, iau = _integral(np.abs(error), t), _integral(np.abs(u), t)
    else:
        iae, iau = (np.asarray(v, dtype=float) for v in integrals)
    last = t >= t[-1] - window
    return {
        "IAE": iae,
        "IAU": iau,
        "IAE_mean": iae / horizon,
        "IAU_mean": iau / horizon,
        "RMSE": np.sqrt(_integral(error**2, t) / horizon),
        "max_err_last5": np.max(np.abs(error[..., last, :]), axis=-2),
        "IAU_first1": _integral(np.abs(u[..., t <= t[0] + 1.0, :]), t[t <= t[0] + 1.0]),
    }


def metric_column(name: str, channel: int) -> str:
    """The column name of channel `channel` (1-based) of a per-output metric: `IAE_1`, `RMSE_2`.

    The one spelling of a metric channel, in metrics.csv (`it2exp.traces.metrics_frame`) and
    in every report page."""
    return f"{name}_{channel}"


def split_metric_column(column: str) -> tuple[str, int]:
    """(`IAE`, 1) from `IAE_1`: the inverse of `metric_column`."""
    name, channel = column.rsplit("_", 1)
    return name, int(channel)
