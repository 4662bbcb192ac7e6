"""Replicas: each cell's numbers over R runs whose x(0) moved by ~1e-12, and its class
(stable | erratic | single); the method is in docs/report-paper.md ("Replicas")."""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Dict, Optional, Sequence, Tuple

import numpy as np
import pandas as pd

from . import ReportError, cfg_get
from .cells import metric_column, table_columns as metric_columns
from .frame import cell_runs, cells, channels, config_of, table_values
from .render import MISSING, fixed, sig

STABLE_THRESHOLD = 1e-3
STABLE, ERRATIC, SINGLE = "stable", "erratic", "single"
BAND = (5.0, 95.0)  # percentiles of the band printed for erratic cells
MIN_DIGITS, MAX_DIGITS = 2, 10  # bounds of the significant digits replicas.csv prints
STATS = ("median", "p5", "p95", "min", "max")


def relative_spread(values: np.ndarray) -> float:
    """(max - min) / |median|; 0 for identical values, inf when the median is 0 but they differ."""
    values = np.asarray(values, float)
    if values.size == 0:
        return math.nan
    width, med = float(np.ptp(values)), abs(float(np.median(values)))
    return 0.0 if width == 0.0 else width / med if med > 0 else math.inf


def summary(values: np.ndarray) -> Dict[str, float]:
    """median, p5, p95, min, max and the relative spread of `values` (NaN for none)."""
    values = np.asarray(values, float)
    if values.size == 0:
        return {k: math.nan for k in STATS + ("spread",)}
    p5, p95 = np.percentile(values, BAND)
    return {"median": float(np.median(values)), "p5": float(p5), "p95": float(p95),
            "min": float(np.min(values)), "max": float(np.max(values)), "spread": relative_spread(values)}


@dataclass
class Replicas:
    """One cell's replica statistics and its class."""
    key: Tuple[str, str, str]  # (case name, approximator, controller)
    klass: str
    runs: int
    diverged: int
    metrics: Dict[str, Dict[str, float]]  # column -> summary()
    x0_move: float = 0.0  # the config's plant.x0_noise_std: how far each replica's x(0) moved

    @property
    def diverged_share(self) -> float:
        return self.diverged / self.runs if self.runs else math.nan

    @property
    def spread(self) -> float:
        """The largest metric spread (NaN when no replica is ok)."""
        return max((s["spread"] for s in self.metrics.values() if not math.isnan(s["spread"])), default=math.nan)


def classify(frame: pd.DataFrame, key: Tuple[str, str, str], threshold: float = STABLE_THRESHOLD) -> Replicas:
    """The replica statistics and class of the cell `key` of the runs frame."""
    rows = cell_runs(frame, key[0], key[1:])
    m, metrics = channels(frame, rows), {}
    for kind in ("IAE", "IAU"):
        samples = table_values(frame, rows, kind)  # (ok runs, m)
        metrics.update({metric_column(kind, i + 1): summary(samples[:, i]) for i in range(m)})
    diverged = int((rows["status"] != "ok").sum())
    if diverged or any(not metrics[c]["spread"] < threshold for c in metric_columns(m)):
        klass = ERRATIC
    else:
        klass = SINGLE if len(rows) < 2 else STABLE
    x0_move = cfg_get(config_of(frame, rows["path"].iloc[0]), "plant.x0_noise_std", 0.0)
    return Replicas(tuple(key), klass, len(rows), diverged, metrics, float(x0_move or 0.0))


def classify_all(frame: pd.DataFrame, threshold: float = STABLE_THRESHOLD) -> Dict[Tuple[str, str, str], Replicas]:
    """Every cell's `Replicas`, by (case, approximator, controller)."""
    return {key: classify(frame, key, threshold) for key in cells(frame).index}


def check_threshold(value) -> float:
    """The stable threshold as a float > 0, else ReportError naming the option."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ReportError(f"stable-threshold: must be a number > 0, got {value!r}") from None
    if not x > 0 or math.isinf(x):
        raise ReportError(f"stable-threshold: must be a finite number > 0, got {value!r}")
    return x


def supported_digits(spread: float) -> int:
    """Significant digits a relative spread supports: 1 + floor(-log10 spread), in [MIN, MAX]."""
    if math.isnan(spread) or math.isinf(spread):
        return MIN_DIGITS
    return MAX_DIGITS if spread == 0.0 else int(np.clip(1 + math.floor(-math.log10(spread)), MIN_DIGITS, MAX_DIGITS))


def band_decimals(p5: float, p95: float, at_most: int) -> int:
    """Decimals an erratic value may print with (negative: rounded to tens, hundreds, ...): the
    last digit of the p5-p95 width to two significant digits, at most `at_most`."""
    width = p95 - p5
    return int(min(at_most, 1 - math.floor(math.log10(width)))) if width > 0 and not math.isinf(width) else at_most


def _plain(x: float, digits: int) -> str:
    """x to `digits` significant digits in positional notation (950, not 9.5e+02)."""
    if math.isnan(x) or math.isinf(x) or x == 0.0:
        return sig(x, digits)
    decimals = digits - 1 - math.floor(math.log10(abs(x)))
    return f"{round(x, decimals) + 0.0:.{max(0, decimals)}f}"


def replicas_csv(reps: Sequence[Replicas]) -> str:
    """Per cell its class and, per metric, the STATS and spread to the digits the spread supports."""
    cols = metric_columns(max((len(r.metrics) // 2 for r in reps), default=2))
    rows = []
    for r in reps:
        row = dict(zip(("case", "approximator", "controller"), r.key), **{
            "class": r.klass, "runs": r.runs, "diverged": r.diverged, "diverged_share": f"{r.diverged_share:.4g}"})
        for col, s in ((c, r.metrics.get(c)) for c in cols):
            digits = supported_digits(s["spread"]) if s else 0
            row.update({f"{col}_{k}": _plain(s[k], digits) if s else "" for k in STATS})
            row[f"{col}_spread"] = sig(s["spread"], 2) if s else ""
        rows.append(row)
    return pd.DataFrame(rows).to_csv(index=False)


def replicas_table(reps: Sequence[Replicas], decimals: int) -> pd.DataFrame:
    """The replica table; `decimals`: those the tables print a stable value with. A metric "prints
    alike" when its replicas' min and max round alike."""
    def alike(r) -> str:
        differ = [c for c, s in r.metrics.items() if fixed(s["min"], decimals) != fixed(s["max"], decimals)]
        return MISSING if r.klass == ERRATIC else "all" if not differ else "all but " + ", ".join(differ)

    def spreads(r, kind) -> str:
        return ", ".join(sig(s["spread"], 2) for c, s in r.metrics.items() if c.startswith(kind))
    return pd.DataFrame([{"case": r.key[0], "approximator": f"`{r.key[1]}`", "controller": f"`{r.key[2]}`",
                          "class": f"**{r.klass}**", "largest spread": sig(r.spread, 2),
                          "spread IAE": spreads(r, "IAE"), "spread IAU": spreads(r, "IAU"),
                          "diverged": f"{r.diverged}/{r.runs}",
                          f"replicas print alike at {decimals} decimals": alike(r)}
                         for r in reps])


def write_replicas(frame: pd.DataFrame, out_dir, files: dict, threshold: float = STABLE_THRESHOLD,
                   decimals: int = 3) -> Dict[str, object]:
    """replicas.csv into `files` (path: text); its table and the cells' Replicas."""
    reps = sorted(classify_all(frame, threshold).values(), key=lambda r: r.key)
    files[Path(out_dir) / "replicas.csv"] = replicas_csv(reps)
    return {"table": replicas_table(reps, decimals), "replicas": {r.key: r for r in reps}}


def display(values: np.ndarray, klass: Optional[str], decimals: int) -> Dict[str, object]:
    """How a cell's column prints (`ours` its median): stable/single, at `decimals`; erratic, with its
    p5-p95 band, at the decimals the band supports (see band_decimals)."""
    s = summary(values)
    if klass != ERRATIC or math.isnan(s["median"]):
        return {"ours": s["median"], "decimals": decimals, "band": None}
    return {"ours": s["median"], "decimals": band_decimals(s["p5"], s["p95"], decimals), "band": (s["p5"], s["p95"])}
