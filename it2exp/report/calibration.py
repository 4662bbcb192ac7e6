"""Calibration of the paper's unstated settings against Table 1.

    it2exp-report calibration [DIR] [--out reports/calibration.md] [--experiments conf/experiment]

DIR (default experiments/calibration) holds the grid sweep `make calibration` runs: the
paper's pair, type-1 = type1 + baseline and type-2 = it2 + iait2f, on cases 1-3, over the
centre spread s (7 centres on [-s, s]), the sigma convention (std | variance) and, for
the IT2 side, the footprint half-width delta, each simulated once to the longest horizon.
Two more settings need no simulation: the horizon T (the runs are deterministic, so a
T-second run's metrics are those of the first T seconds of a longer one; recomputed here
from the stored traces with `it2exp.metrics.tracking_metrics`) and what Table 1's IAE is:
the integral of |e| or its time mean (integral / T), IAU being the integral of |u| (its
values, ~60 for |u_1| of a few N m, are integrals). As a diagnostic the page also scores
the four readings of (IAE, IAU), among them the two `errata.metric` can select, since that
switch applies one reading to both.

For every combination the residual is the mean squared log-ratio of our 12 Table 1 numbers
(3 cases x 2 sides x IAE_1, IAE_2, IAU_1, IAU_2) to the published ones; a run that
diverged before T makes it infinite. The page reports the best combination, its residual,
the residual of our defaults, the numbers side by side, and how identifiable each setting
is: the residual along each setting with the others at their best (a slice) and with the
others re-optimised (a profile). With --experiments it writes the best settings as
`calibrated_case{1,2,3}.yaml` (named experiments, never the default). It never simulates.
"""
from __future__ import annotations

import itertools
import math
from pathlib import Path
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np
import pandas as pd

from .. import stats
from . import ReportError, paper_values
from ..metrics import tracking_metrics
from .cells import PAIR as SIDES, case_number, side_of
from .frame import config_value, find_traces, runs, traces_of
from .output import Output
from .render import md_table, render, shown as _shown, sig as g

DEFAULT_INPUT = "experiments/calibration"
DEFAULT_OUT = "reports/calibration.md"
HORIZONS = (5.0, 10.0, 15.0, 20.0, 25.0, 30.0)
READINGS = ("integral", "mean")
COLUMNS = paper_values.COLUMNS  # IAE_1, IAE_2, IAU_1, IAU_2
DEFAULTS = {"spread": 3.0, "sigma_is": "std", "delta": 0.5, "horizon": 20.0, "reading": "integral"}
SETTINGS = ("spread", "sigma_is", "delta", "horizon", "reading")
LABELS = {"spread": "centre spread s (7 centres on [−s, s])", "sigma_is": "σ = 2 read as",
          "delta": "IT2 footprint half-width δ", "horizon": "horizon T [s]",
          "reading": "Table 1's IAE read as (IAU: the integral)"}


def spread_of(centres) -> float:
    """The outermost |centre|: the spread s of 7 centres on [−s, s] (also the ablation's setting)."""
    return round(float(max(abs(float(c)) for c in centres)), 6)


# --------------------------------------------------------------------------- loading
def _integrals(run: dict, status: str, diverged_time: float, horizon: float, horizons: Sequence[float]) -> dict:
    """T -> (IAE_1, IAE_2, IAU_1, IAU_2) integrals over t <= T of one run's traces; inf when it
    diverged before T (or at an unknown time)."""
    div_t = math.inf if status == "ok" else diverged_time
    out = {}
    for T in horizons:
        if T > horizon + 1e-9:
            continue
        if math.isnan(div_t) or div_t <= T:
            out[T] = np.full(4, np.inf)
            continue
        keep = run["t"] <= T + 1e-9
        mt = tracking_metrics(run["t"][keep], run["y"][keep], run["y_ref"][keep], run["u"][keep])
        out[T] = np.concatenate([np.atleast_1d(mt["IAE"])[:2], np.atleast_1d(mt["IAU"])[:2]])
    return out


def load(paths: Sequence, horizons: Sequence[float] = HORIZONS) -> Tuple[pd.DataFrame, List[str]]:
    """The grid's runs, one row per file (its lowest seed: the runs carry no randomness) with
    its case, side, settings, horizon, centres and metrics per horizon (`integrals`), and
    consistency notes."""
    if not find_traces(paths):
        raise ReportError(f"no traces.h5 found under {', '.join(map(str, paths))}; run `make calibration` first")
    frame = runs(paths).drop_duplicates("path")  # sorted by seed: each file's lowest
    frame = frame.assign(case_no=frame["case"].map(case_number),
                         side=[side_of(a, c) for a, c in zip(frame["approximator"], frame["controller"])])
    paper = frame["case_no"].notna() & frame["side"].notna()
    notes = [f"`{f}` skipped (not a case of the paper's pair)" for f in frame.loc[~paper, "path"]]
    frame = frame[paper]
    if frame.empty:
        raise ReportError("no run of the paper's pair (type1+baseline, it2+iait2f) on case 1-3 found")
    centres = config_value(frame, "approximator.centres", [])
    grid = pd.DataFrame({
        "case": frame["case_no"].astype(int), "side": frame["side"],
        "spread": centres.map(spread_of), "sigma_is": config_value(frame, "approximator.sigma_is").astype(str),
        "delta": pd.Series([None if side == "type-1" else float(d)  # object: None is not a NaN delta
                            for side, d in zip(frame["side"], config_value(frame, "approximator.delta"))],
                           index=frame.index, dtype=object),
        "horizon": config_value(frame, "sim.horizon").astype(float),
        "centres": centres.map(lambda c: tuple(float(x) for x in c)), "path": frame["path"]})
    key = ["case", "side", "spread", "sigma_is", "delta"]
    dup = grid[grid.astype({"delta": str}).duplicated(key, keep=False)]
    if len(dup):
        raise ReportError(f"{dup['path'].iloc[0]} and {dup['path'].iloc[1]} are the same grid point "
                          f"{tuple(dup[key].iloc[0])}")
    integrals = []
    for (i, row), run in zip(frame.iterrows(), traces_of(frame)):
        h = grid.loc[i, "horizon"]
        values = _integrals(run, row["status"], row["diverged_time"], h, horizons)
        if row["status"] == "ok" and h in values:  # our recomputation against the runner's
            stored = row[["IAE_1", "IAE_2", "IAU_1", "IAU_2"]].to_numpy(dtype=float)
            if not np.allclose(stored, values[h], rtol=1e-9, atol=1e-12):
                raise ReportError(f"{row['path']}: metrics recomputed from the traces {values[h]} differ from "
                                  f"the stored ones {stored}")
        integrals.append(values)
    return grid.assign(integrals=integrals).reset_index(drop=True), notes


# --------------------------------------------------------------------------- the residual grid
PAPER = np.array([[paper_values.TABLE1[c][s][col] for col in COLUMNS] for c in (1, 2, 3) for s in SIDES])  # (6, 4)


def _numbers(lookup, spread, sigma, delta, T, reading: Tuple[str, str]) -> Optional[np.ndarray]:
    """Our (6, 4) Table 1 (rows: case 1 type-1, case 1 type-2, ...) or None if a run is missing."""
    rows = []
    for case in (1, 2, 3):
        for side in SIDES:
            r = lookup.get((case, side, spread, sigma, None if side == "type-1" else delta))
            if r is None or T not in r.integrals:
                return None
            v = r.integrals[T].copy()
            if reading[0] == "mean":
                v[:2] = v[:2] / T
            if reading[1] == "mean":
                v[2:] = v[2:] / T
            rows.append(v)
    return np.array(rows)


def grid(runs: pd.DataFrame, split: bool = False, horizons: Sequence[float] = HORIZONS) -> List[dict]:
    """Every combination with all 6 runs present: settings, residual, our (6, 4) numbers.

    split=False: the IAE reading varies, IAU is the integral (the calibrated setting);
    split=True: every (IAE, IAU) reading pair (a diagnostic; `errata.metric` selects the
    equal pairs)."""
    lookup = {(r.case, r.side, r.spread, r.sigma_is, r.delta): r for r in runs.itertuples()}
    spreads = sorted(set(runs["spread"]))
    sigmas = sorted(set(runs["sigma_is"]))
    deltas = sorted({d for d in runs["delta"] if d is not None})
    readings = (list(itertools.product(READINGS, READINGS)) if split else [(x, "integral") for x in READINGS])
    out = []
    for spread, sigma, delta, T, reading in itertools.product(spreads, sigmas, deltas, horizons, readings):
        ours = _numbers(lookup, spread, sigma, delta, T, reading)
        if ours is None:
            continue
        out.append({"spread": spread, "sigma_is": sigma, "delta": delta, "horizon": T,
                    "reading": reading[0] if not split else f"IAE {reading[0]}, IAU {reading[1]}",
                    "residual": float(stats.mean_squared_log_ratio(ours, PAPER)), "ours": ours})
    return out


def best(rows: List[dict]) -> dict:
    return min(rows, key=lambda r: (r["residual"], r["spread"], r["sigma_is"], r["delta"], r["horizon"], r["reading"]))


def _is(r: dict, settings: dict) -> bool:
    return all(r[k] == v for k, v in settings.items())


def slice_and_profile(rows: List[dict], at: dict, setting: str) -> List[Tuple[object, float, float]]:
    """(level, residual with the other settings at `at`, minimum over the other settings)."""
    levels = sorted({r[setting] for r in rows}, key=lambda v: (isinstance(v, str), v))
    out = []
    for level in levels:
        others = {k: at[k] for k in SETTINGS if k != setting}
        sl = [r["residual"] for r in rows if r[setting] == level and _is(r, others)]
        pr = [r["residual"] for r in rows if r[setting] == level]
        out.append((level, sl[0] if sl else math.nan, min(pr) if pr else math.nan))
    return out


def identifiability(profile: List[Tuple[object, float, float]], column: int = 1) -> str:
    """How sharply the residual singles out the best level (slice or profile column)."""
    vals = sorted((p[column], p[0]) for p in profile if np.isfinite(p[column]))
    failed = sum(1 for p in profile if not np.isfinite(p[column]))
    tail = f"; {failed} level(s) diverge" if failed else ""
    if len(vals) < 2:
        return ("only the best level runs" + tail) if vals else "every level diverges"
    lo, second = vals[0][0], vals[1][0]
    near = sum(1 for v, _ in vals if v <= lo * 1.1 + 1e-12)
    ratio = second / lo if lo > 0 else math.inf
    word = "well identified" if ratio >= 1.5 and near == 1 else ("weakly identified" if ratio >= 1.1 else
                                                                  "not identified")
    return f"{word} (next-best level ×{ratio:.2f} the residual; {near} of {len(vals)} levels within 10 %{tail})"


# --------------------------------------------------------------------------- page
def _marks(is_best: bool, is_default: bool) -> str:
    marks = [m for m, on in (("best", is_best), ("default", is_default)) if on]
    return f" ({', '.join(marks)})" if marks else ""


def settings_text(r: dict) -> str:
    reading = r["reading"] if "," in r["reading"] else f"IAE {r['reading']}, IAU integral"
    return (f"s = {g(r['spread'])}, σ as `{r['sigma_is']}`, δ = {g(r['delta'])}, T = {g(r['horizon'])} s, "
            f"reading {reading}")


def _numbers_table(b: dict, d: Optional[dict]) -> str:
    body = []
    for i, (case, side) in enumerate((c, s) for c in (1, 2, 3) for s in SIDES):
        for j, col in enumerate(COLUMNS):
            paper = PAPER[i, j]
            row = [str(case), side, col, paper_values.printed(case, side, col), g(b["ours"][i, j]),
                   g(b["ours"][i, j] / paper, 3)]
            if d is not None:
                row += [g(d["ours"][i, j]), g(d["ours"][i, j] / paper, 3)]
            body.append(row)
    head = ["case", "side", "column", "paper", "best: ours", "best: ours/paper"]
    if d is not None:
        head += ["defaults: ours", "defaults: ours/paper"]
    return md_table(head, body, ["l", "l", "l", "r", "r", "r"] + (["r", "r"] if d is not None else []))


READINGS_SHOWN = (("both integrals (`errata.metric=integral`)", "IAE integral, IAU integral"),
                  ("both time means (`errata.metric=mean`)", "IAE mean, IAU mean"),
                  ("IAE the integral, IAU the mean", "IAE integral, IAU mean"),
                  ("IAE the mean, IAU the integral", "IAE mean, IAU integral"))


def _typical(residual: float) -> str:
    """exp(sqrt(residual)): the typical factor between ours and the paper's."""
    return g(math.exp(math.sqrt(residual)) if np.isfinite(residual) else math.inf, 3)


def _level(v) -> str:
    return g(v) if isinstance(v, float) else str(v)


def page(runs: pd.DataFrame, rows: List[dict], split_rows: List[dict], notes: List[str], sources: str,
         defaults: dict = DEFAULTS) -> str:
    """calibration.md: templates/calibration.md.j2 filled from the grid."""
    b = best(rows)
    d = next((r for r in rows if _is(r, defaults)), None)
    levels = {k: sorted({r[k] for r in rows}, key=lambda v: (isinstance(v, str), v)) for k in SETTINGS}
    readings = []
    for label, pair in READINGS_SHOWN:
        sub = [r for r in split_rows if r["reading"] == pair]
        if sub:
            sb = best(sub)
            readings.append({"label": label, "residual": g(sb["residual"]), "typical": _typical(sb["residual"]),
                             **{k: g(sb[k]) for k in ("spread", "delta", "horizon")}, "sigma_is": sb["sigma_is"]})
    settings = []
    for k in SETTINGS:
        prof = slice_and_profile(rows, {s: b[s] for s in SETTINGS}, k)
        settings.append({"label": LABELS[k], "slice": identifiability(prof, 1), "profile": identifiability(prof, 2),
                         "table": md_table(["level", "slice residual", "profile residual"],
                                           [[_level(lv) + _marks(lv == b[k], lv == defaults[k]), g(sl), g(pr)]
                                            for lv, sl, pr in prof], ["l", "r", "r"])})
    top = sorted(rows, key=lambda r: r["residual"])[:10]
    return render(
        "calibration.md.j2",
        best={"text": settings_text(b), "residual": g(b["residual"]), "typical": _typical(b["residual"])},
        default=d and {"text": settings_text(d), "residual": g(d["residual"]), "typical": _typical(d["residual"]),
                       "ratio": g(d["residual"] / b["residual"], 3)},
        readings=readings, n_runs=len(runs), n_rows=len(rows),
        grid=", ".join(f"{LABELS[k]} ∈ {{{', '.join(_level(v) for v in levels[k])}}}" for k in SETTINGS),
        numbers=_numbers_table(b, d), settings=settings,
        top=md_table(["rank", "s", "σ as", "δ", "T [s]", "reading", "residual"],
                     [[str(i + 1), g(r["spread"]), r["sigma_is"], g(r["delta"]), g(r["horizon"]), r["reading"],
                       g(r["residual"])] for i, r in enumerate(top)], ["r", "r", "l", "r", "r", "l", "r"]),
        longest=g(runs["horizon"].max()), sources=sources,
        notes=notes and "; ".join(notes[:10]) + (f" (+{len(notes) - 10} more)" if len(notes) > 10 else ""))


def experiment_files(b: dict, runs: pd.DataFrame) -> Dict[str, str]:
    centres = runs.loc[runs["spread"] == b["spread"], "centres"].iloc[0]
    files = {}
    for case in (1, 2, 3):
        files[f"calibrated_case{case}.yaml"] = "\n".join([
            "# @package _global_",
            f"# Case {case} with the settings that bring our Table 1 closest to the published one (mean squared",
            f"# log-ratio {b['residual']:.4g} over the 12 numbers of the paper's pair; reports/calibration.md).",
            "# Generated by `make calibration` (it2exp-report calibration --experiments); do not edit by hand.",
            "# A named experiment, never the default:",
            f"#   it2exp-run experiment=calibrated_case{case} [approximator=type1 controller=baseline]",
            "defaults:",
            f"  - case{case}",
            "  - _self_",
            "",
            f"name: calibrated_case{case}",
            "approximator:",
            f"  centres: [{', '.join(f'{c:g}' for c in centres)}]",
            f"  sigma_is: {b['sigma_is']}",
            f"  delta: {b['delta']:g}  # the IT2 footprint; the type-1 approximator has none (ignored)",
            "sim:",
            f"  horizon: {b['horizon']:g}",
            *(["# Table 1's IAE is the time mean of |e| (metrics.csv: IAE_mean_i), its IAU the integral",
                "# (IAU_i); errata.metric applies one reading to both, so it stays at the IAU's.",
                "errata:", "  metric: integral"] if b["reading"] == "mean" else
              ["errata:", "  metric: integral  # Table 1's IAE and IAU: integrals (metrics.csv IAE_i, IAU_i)"]),
            "",
        ])
    return files


def write(paths: Sequence, out, experiments: Optional[str] = None, horizons: Sequence[float] = HORIZONS,
          defaults: Optional[dict] = None) -> dict:
    targets = [Path(out)] + ([Path(experiments) / f"calibrated_case{c}.yaml" for c in (1, 2, 3)]
                             if experiments else [])
    with Output(files=targets) as output:
        runs, notes = load(paths, horizons)
        rows = grid(runs, horizons=horizons)
        if not rows:
            raise ReportError("no complete grid combination (every case and side at one setting) found")
        split_rows = grid(runs, split=True, horizons=horizons)
        sources = ", ".join(f"`{_shown(Path(p))}`" for p in paths)
        b = best(rows)
        files = {Path(experiments) / name: text for name, text in experiment_files(b, runs).items()} \
            if experiments else {}
        output.publish({Path(out): page(runs, rows, split_rows, notes, sources, defaults or DEFAULTS), **files})
    return {"runs": runs, "rows": rows, "best": b, "page": Path(out), "experiments": list(files)}


COMMAND = "calibration"
ORDER = 30
HELP = "the calibration page"


def arguments(p) -> None:
    p.add_argument("paths", nargs="*", metavar="DIR", help=f"the grid sweep (default {DEFAULT_INPUT})")
    p.add_argument("--out", default=DEFAULT_OUT)
    p.add_argument("--experiments", help="write calibrated_case{1,2,3}.yaml into this directory")
    p.add_argument("--horizons", default=",".join(f"{h:g}" for h in HORIZONS),
                   help="horizons T to evaluate, comma-separated (default %(default)s)")


def main(args) -> str:
    try:
        horizons = tuple(float(h) for h in args.horizons.split(","))
    except ValueError:
        raise ReportError(f"--horizons: not a comma-separated list of numbers: {args.horizons!r}") from None
    r = write(args.paths or [DEFAULT_INPUT], args.out, args.experiments, horizons)
    b = r["best"]
    return (f"{len(r['runs'])} runs, {len(r['rows'])} combinations; best residual {b['residual']:.4g} "
            f"({settings_text(b)}) -> {r['page']}")
