"""Forensic calibration: which settings and readings of the paper bring our Table 1 to the published one.

    it2exp-report calibration [DIR] [--out reports/calibration.md] [--experiments conf/experiment]

DIR (default experiments/calibration) holds the sweep `make calibration` runs: the paper's
pair (type-1 = type1 + baseline, type-2 = it2 + iait2f) on cases 1-3, each run once (no
random source) to the longest horizon, over the continuous settings (centre spread s: 7
centres on [-s, s]; the sigma convention; delta on the IT2 side) crossed with the paper's
discrete readings, each an errata switch read from the run's config: the drift sign
(errata 3), the adaptation sign (2), x_hat(0), K_C (1) and, on the type-1 side, the
baseline (9 / 9b: `controller.g_min`). The rest needs no simulation (`readings`): what
Table 1's IAE and IAU are (integral, time mean, RMS, sum of samples; each on its own) and
the window [start, T] they cover, recomputed from the stored traces.

A combination's residual is the mean squared log-ratio of our 24 numbers (3 cases x 2 sides x
IAE_1, IAE_2, IAU_1, IAU_2) to the published ones, inf when a run diverged before T. The
page reports the best combination, the best of the continuous grid alone (the discrete
readings at our defaults, IAU the integral from t = 0, IAE the integral or the mean), our
defaults, the ten best with Table 1's qualitative features (`readings.FEATURES`), each
setting's identifiability (slice: the others at the best; profile: re-optimised) and a
figure of log(ours/paper). With --experiments it writes the best settings as
`calibrated_case{1,2,3}.yaml` (named experiments, never the default). It never simulates.
"""
from __future__ import annotations

import io
import itertools
import json
import math
from pathlib import Path
from typing import Dict, Optional, Sequence

import numpy as np
import pandas as pd

from .. import stats
from . import ReportError, cfg_get, paper_values
from .cells import SIDES, case_number, side_of
from .frame import find_traces, runs, traces_of
from .output import Output
from .readings import FEATURES, METRICS, features, window_readings
from .render import render, shown, sig as g

DEFAULT_INPUT = "experiments/calibration"
DEFAULT_OUT = "reports/calibration.md"
HORIZONS = (5.0, 10.0, 15.0, 20.0, 25.0, 30.0)
STARTS = (0.0, 0.5, 1.0, 2.0, 5.0)
COLUMNS = paper_values.COLUMNS  # IAE_1, IAE_2, IAU_1, IAU_2
PAPER = np.array([[paper_values.TABLE1[c][s][col] for col in COLUMNS] for c in (1, 2, 3) for s in SIDES])  # (6, 4)
# each setting: (config key, or None when read from the traces; short name; label; our default)
SETTINGS = {
    "spread": ("approximator.centres", "s", "centre spread s (7 centres on [−s, s], errata 8a)", 3.0),
    "sigma_is": ("approximator.sigma_is", "σ as", "σ = 2 read as (errata 8b)", "std"),
    "delta": ("approximator.delta", "δ", "IT2 footprint half-width δ", 0.5),
    "drift_sign": ("errata.drift_sign", "drift", "drift sign (errata 3)", "eq64"),
    "adapt_sign": ("errata.adapt_sign", "adapt", "adaptation sign (errata 2)", "derived"),
    "xhat0": ("plant.xhat0", "x̂(0)", "x̂(0) (Sec. 5.1 prints [1, 0, 0.5, 0]; x(0) = [1, 1, 0.5, 0])", "[1, 0, 0.5, 0]"),
    "kc": ("errata.kc", "K_C", "K_C (errata 1)", "corrected"),
    "baseline": ("controller.g_min", "[24]", "type-1 baseline (errata 9 / 9b)", "9"),
    "iae": (None, "IAE", "Table 1's IAE read as", "integral"),
    "iau": (None, "IAU", "Table 1's IAU read as", "integral"),
    "start": (None, "from [s]", "window start [s]", 0.0),
    "horizon": (None, "T [s]", "window end = horizon T [s]", 20.0),
}
DEFAULTS = {k: v[3] for k, v in SETTINGS.items()}
RUN_SETTINGS = [k for k, v in SETTINGS.items() if v[0]]
SHARED = [k for k in RUN_SETTINGS if k not in ("delta", "baseline")]  # one value for both sides
FEATURE_KEYS = tuple(FEATURES)
#: the grid of the calibration before the discrete readings: the rest at our defaults
CONTINUOUS = {"drift_sign": ["eq64"], "adapt_sign": ["derived"], "xhat0": ["[1, 0, 0.5, 0]"], "kc": ["corrected"],
              "baseline": ["9"], "iae": ["integral", "mean"], "iau": ["integral"], "start": [0.0]}


def spread_of(centres) -> float:
    """The outermost |centre|: the spread s of 7 centres on [−s, s] (also the ablation's setting)."""
    return round(float(max(abs(float(c)) for c in centres)), 6)


def _vector(v) -> str:
    return "[" + ", ".join(f"{float(x):g}" for x in v) + "]"


def _baseline(g_min) -> str:
    """(9) has no g_min (None in the config; NaN once a column mixes it with 9b's floats)."""
    return "9" if g_min is None or (isinstance(g_min, float) and math.isnan(g_min)) else f"9b (g_min = {g_min:g})"


_LEVEL = {"spread": spread_of, "xhat0": _vector, "baseline": _baseline}


# --------------------------------------------------------------------------- loading
def load(paths: Sequence, horizons: Sequence[float] = HORIZONS, starts: Sequence[float] = STARTS) -> pd.DataFrame:
    """One row per (run, metric reading, start, end): its case, side, settings and the 4 numbers."""
    if not find_traces(paths):
        raise ReportError(f"no traces.h5 found under {', '.join(map(str, paths))}; run `make calibration` first")
    frame = runs(paths).drop_duplicates("path")  # sorted by seed: each file's lowest
    # frame.attrs holds every file's config, and pandas deep-copies attrs into every column,
    # row and selection taken from the frame: over the grid's ~1900 files that made this
    # function take many minutes. The configs are read from `files` here, not through attrs.
    files, frame.attrs = frame.attrs["files"], {}

    def config_value(dotted: str) -> pd.Series:  # frame.config_value without attrs
        return frame["path"].map(lambda p: cfg_get(files[p]["config"], dotted))

    frame = frame.assign(case_no=frame["case"].map(case_number),
                         side=[side_of(a, c) for a, c in zip(frame["approximator"], frame["controller"])])
    frame = frame[frame["case_no"].notna() & frame["side"].notna()]
    if frame.empty:
        raise ReportError("no run of the paper's pair (type1+baseline, it2+iait2f) on case 1-3 found")
    values = {k: config_value(SETTINGS[k][0]).map(_LEVEL.get(k, str)) for k in RUN_SETTINGS}
    values["delta"] = config_value("approximator.delta").astype(float).where(frame["side"] == "type-2")
    values["baseline"] = values["baseline"].where(frame["side"] == "type-1")
    values["horizon"] = config_value("sim.horizon").astype(float)
    setting = pd.DataFrame({"case": frame["case_no"].astype(int), "side": frame["side"], **values})
    datasets = traces_of(frame)
    parts = []
    for (i, row), run in zip(frame.iterrows(), datasets):
        ends = sorted(T for T in horizons if T <= setting.loc[i, "horizon"] + 1e-9)
        div_t = math.inf if row["status"] == "ok" else row["diverged_time"]
        alive = [T for T in ends if T < div_t]  # diverged before T (or at an unknown time, NaN): inf
        v = np.full((len(METRICS), len(starts), len(ends), 4), np.inf)
        if alive:
            e = window_readings(run["t"], np.abs(run["y"] - run["y_ref"]), starts, alive)
            u = window_readings(run["t"], np.abs(run["u"]), starts, alive)
            v[:, :, :len(alive)] = np.stack([np.concatenate([e[m], u[m]], axis=-1) for m in METRICS])
        if row["status"] == "ok" and setting.loc[i, "horizon"] in ends:  # ours against the loop's integrals
            stored = row[["IAE_1", "IAE_2", "IAU_1", "IAU_2"]].to_numpy(dtype=float)
            if not np.allclose(stored, v[0, 0, ends.index(setting.loc[i, "horizon"])], rtol=1e-9, atol=1e-12):
                raise ReportError(f"{row['path']}: the integrals of its traces differ from its stored metrics {stored}")
        index = pd.MultiIndex.from_product([METRICS, starts, ends], names=["metric", "start", "horizon"])
        part = pd.DataFrame(v.reshape(-1, 4), index=index, columns=COLUMNS).reset_index()
        parts.append(part.assign(**setting.loc[i].drop("horizon").to_dict(), path=row["path"]))
    long = pd.concat(parts, ignore_index=True)
    dup = long[long.duplicated(["case", "side", "metric", "start", "horizon"] + RUN_SETTINGS, keep=False)]
    if len(dup):
        raise ReportError(f"{' and '.join(dup['path'].unique()[:2])} are the same grid point")
    return long


# --------------------------------------------------------------------------- the residual grid
def grid(long: pd.DataFrame) -> tuple[pd.DataFrame, np.ndarray]:
    """Every combination with all 6 runs: its settings, residual and features, and our (n, 6, 4) numbers."""
    deltas = long["delta"].dropna().unique()
    baselines = long["baseline"].dropna().unique()
    sides = pd.concat([long[long["side"] == "type-1"].drop(columns="delta").merge(pd.DataFrame({"delta": deltas}), how="cross"),
                       long[long["side"] == "type-2"].drop(columns="baseline").merge(
                           pd.DataFrame({"baseline": baselines}), how="cross")])
    key = RUN_SETTINGS + ["start", "horizon"]
    wide = sides.set_index(key + ["metric", "case", "side"])[list(COLUMNS)].unstack(["case", "side"])
    wide = wide.reindex(columns=pd.MultiIndex.from_product([COLUMNS, (1, 2, 3), SIDES]))
    cube = wide.to_numpy().reshape(len(wide), 4, 6).transpose(0, 2, 1)  # (n, rows, columns)
    by = {m: pd.Series(range(len(wide)), index=wide.index).xs(m, level="metric") for m in METRICS}
    base = by[METRICS[0]].index
    frames, numbers = [], []
    for a in METRICS:
        for b in METRICS:
            x = np.concatenate([cube[by[a].loc[base].to_numpy(), :, :2], cube[by[b].loc[base].to_numpy(), :, 2:]], axis=-1)
            frames.append(base.to_frame(index=False).assign(iae=a, iau=b))
            numbers.append(x)
    rows, numbers = pd.concat(frames, ignore_index=True), np.concatenate(numbers)
    keep = ~np.isnan(numbers).any(axis=(1, 2))  # a missing run or an empty window
    rows, numbers = rows[keep].reset_index(drop=True), numbers[keep]
    rows = rows.assign(residual=stats.mean_squared_log_ratio(numbers, PAPER, axis=(1, 2)), **features(numbers))
    order = rows.sort_values(["residual"] + list(SETTINGS), kind="stable").index
    return rows.loc[order].reset_index(drop=True), numbers[order]


def _at(rows: pd.DataFrame, settings: Dict[str, list]) -> pd.Series:
    """Which rows have every setting in `settings` at one of its levels."""
    return np.logical_and.reduce([rows[k].isin(v) for k, v in settings.items()])


def slice_and_profile(rows: pd.DataFrame, best: pd.Series, setting: str) -> pd.DataFrame:
    """Per level: the residual with the other settings at `best` (slice), and minimised over them (profile)."""
    others = _at(rows, {k: [best[k]] for k in SETTINGS if k != setting})
    return pd.DataFrame({"slice": rows[others].groupby(setting)["residual"].min(),
                         "profile": rows.groupby(setting)["residual"].min()})


def identifiability(values: pd.Series) -> str:
    """How sharply the residual singles out the best level (a slice or profile column)."""
    present = values.dropna()
    vals, failed = np.sort(present[np.isfinite(present)].to_numpy()), int((~np.isfinite(present)).sum())
    tail = f"; {failed} level(s) diverge" if failed else ""
    if len(vals) < 2:
        return ("only the best level runs" + tail) if len(vals) else "every level diverges"
    near, ratio = int((vals <= vals[0] * 1.1 + 1e-12).sum()), vals[1] / vals[0] if vals[0] > 0 else math.inf
    word = "well identified" if ratio >= 1.5 and near == 1 else ("weakly identified" if ratio >= 1.1 else "not identified")
    return f"{word} (next-best level ×{ratio:.2f} the residual; {near} of {len(vals)} levels within 10 %{tail})"


# --------------------------------------------------------------------------- page
def typical(residual: float) -> float:
    """exp(√residual): the typical factor between ours and the paper's."""
    return math.exp(math.sqrt(residual)) if np.isfinite(residual) else math.inf


def _level(v) -> str:
    return g(v) if isinstance(v, (float, np.floating)) else str(v)


def describe(r: pd.Series) -> dict:
    """A combination for the template: its settings as text, residual, typical factor, features."""
    return {"settings": {k: _level(r[k]) for k in SETTINGS}, "residual": g(r["residual"]),
            "typical": g(typical(r["residual"]), 3), "features": [k for k in FEATURE_KEYS if r[k]]}


def _marks(level, best, default) -> str:
    marks = [m for m, on in (("best", level == best), ("default", level == default)) if on]
    return _level(level) + (f" ({', '.join(marks)})" if marks else "")


def _top(rows: pd.DataFrame, n: int = 10) -> str:
    top = rows.head(n).assign(rank=range(1, n + 1))[["rank"] + list(SETTINGS) + ["residual"] + list(FEATURE_KEYS)]
    top = top.assign(typical=top["residual"].map(lambda r: g(typical(r), 3)), residual=top["residual"].map(g),
                     **{k: top[k].map({True: "✓", False: "✗"}) for k in FEATURE_KEYS}, **{k: top[k].map(_level)
                                                                                       for k in SETTINGS})
    return top.rename(columns={**{k: f"({k})" for k in FEATURE_KEYS}, **{k: v[1] for k, v in SETTINGS.items()}}
                      ).to_markdown(index=False, disable_numparse=True)


def _numbers(named: Dict[str, np.ndarray]) -> pd.DataFrame:
    """Table 1 long: case, side, column, paper, and ours and ours/paper at each named combination."""
    index = pd.MultiIndex.from_product([(1, 2, 3), SIDES, COLUMNS], names=["case", "side", "column"])
    out = pd.DataFrame({"paper": [paper_values.printed(*i) for i in index]}, index=index)
    for name, x in named.items():
        out[f"{name}: ours"] = x.ravel()
        out[f"{name}: ours/paper"] = x.ravel() / PAPER.ravel()
    return out


def figure_png(table: pd.DataFrame, names: Sequence[str]) -> bytes:
    """log(ours/paper) of the 24 numbers at each named combination, grouped bars."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(12.0, 4.2), layout="constrained")
    ax = fig.subplots()
    x, width = np.arange(len(table)), 0.8 / len(names)
    for k, name in enumerate(names):
        ax.bar(x + (k - (len(names) - 1) / 2) * width, np.log(table[f"{name}: ours/paper"].astype(float)), width, label=name)
    ax.axhline(0.0, color="black", linewidth=0.8)
    ax.set_xticks(x, [f"{c} {s} {col}" for c, s, col in table.index], rotation=90, fontsize=7)
    ax.set_ylabel("log(ours / paper)")
    ax.legend(fontsize=8)
    ax.grid(True, axis="y", alpha=0.3)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    return buf.getvalue()


def _resources(paths: Sequence) -> Optional[dict]:
    """The last record of the sweep's resources log that simulated runs (benchmarks/measure.py)."""
    log = Path(paths[0]) / "resources.json"
    records = json.loads(log.read_text()) if log.is_file() else []
    simulating = [r for r in records if r.get("runs_after", 0) > r.get("runs_before", 0)]
    return simulating[-1] if simulating else None


def named(rows: pd.DataFrame) -> Dict[str, int]:
    """The rows of our defaults (when in the grid), of the best of the continuous grid alone, and the best."""
    default = np.flatnonzero(_at(rows, {k: [v] for k, v in DEFAULTS.items()}))
    return {**({"defaults": int(default[0])} if len(default) else {}),
            "continuous best": int(np.flatnonzero(_at(rows, CONTINUOUS))[0]), "best": 0}


def page(rows: pd.DataFrame, numbers: np.ndarray, long: pd.DataFrame, sources: str, resources: Optional[dict],
         figure: str) -> str:
    """calibration.md: templates/calibration.md.j2 filled from the grid."""
    at = named(rows)
    table = _numbers({name: numbers[i] for name, i in at.items()})
    shown_table = table.assign(**{c: table[c].map(lambda v: g(v, 3 if "/" in c else 4)) for c in table.columns[1:]})
    b = rows.iloc[0]
    settings = []
    for k in SETTINGS:
        prof = slice_and_profile(rows, b, k)
        levels = pd.DataFrame({"level": [_marks(lv, b[k], DEFAULTS[k]) for lv in prof.index],
                               "slice residual": prof["slice"].map(g), "profile residual": prof["profile"].map(g)})
        settings.append({"label": SETTINGS[k][2], "slice": identifiability(prof["slice"]),
                         "profile": identifiability(prof["profile"]),
                         "table": levels.to_markdown(index=False, disable_numparse=True, colalign=("left", "right", "right"))})
    finite = rows[np.isfinite(rows["residual"])]
    reproduced = []  # each feature, then each set of 2, 3 and all 4 of them together
    for size in range(1, len(FEATURE_KEYS) + 1):
        for keys in itertools.combinations(FEATURE_KEYS, size):
            hit = finite[finite[list(keys)].all(axis=1)]
            label = FEATURES[keys[0]] if size == 1 else ("all four" if size == len(FEATURE_KEYS) else
                                                         " and ".join(f"({k})" for k in keys))
            reproduced.append({"key": keys[0] if size == 1 else "", "label": label, "count": len(hit),
                               "best": describe(hit.iloc[0]) if len(hit) else None})
    return render("calibration.md.j2", combos={name: describe(rows.iloc[i]) for name, i in at.items()},
                  short={k: v[1] for k, v in SETTINGS.items()}, features=FEATURES, reproduced=reproduced,
                  n_rows=len(rows), n_finite=len(finite), n_runs=long["path"].nunique(),
                  n_diverged=long.loc[np.isinf(long["IAE_1"]), "path"].nunique(),  # (an empty window is NaN)
                  levels={SETTINGS[k][2]: ", ".join(_level(v) for v in sorted(rows[k].unique())) for k in SETTINGS},
                  top=_top(rows), numbers=shown_table.reset_index().to_markdown(index=False, disable_numparse=True,
                                                                      colalign=["left"] * 3 + ["right"] * len(shown_table.columns)),
                  settings=settings, resources=resources, figure=figure, sources=sources,
                  ratio=g(rows.iloc[at["continuous best"]]["residual"] / b["residual"], 3))


def experiment_files(b: pd.Series, long: pd.DataFrame) -> Dict[str, str]:
    """calibrated_case{1,2,3}.yaml: the best combination as a named experiment."""
    centres = np.linspace(-b["spread"], b["spread"], 7)
    return {f"calibrated_case{case}.yaml": render("calibrated_case.yaml.j2", case=case, b=describe(b), raw=b,
                                                  centres=", ".join(f"{c:g}" for c in centres)) + "\n"
            for case in (1, 2, 3)}


def write(paths: Sequence, out, experiments: Optional[str] = None, horizons: Sequence[float] = HORIZONS,
          starts: Sequence[float] = STARTS) -> dict:
    out = Path(out)
    fig_path = out.with_name(out.stem + "_log_ratio.png")
    targets = [out, fig_path] + ([Path(experiments) / f"calibrated_case{c}.yaml" for c in (1, 2, 3)] if experiments else [])
    with Output(files=targets) as output:
        long = load(paths, horizons, starts)
        rows, numbers = grid(long)
        if rows.empty:
            raise ReportError("no complete grid combination (every case and side at one setting) found")
        files = {Path(experiments) / n: t for n, t in experiment_files(rows.iloc[0], long).items()} if experiments else {}
        sources = ", ".join(f"`{shown(Path(p))}`" for p in paths)
        table = _numbers({name: numbers[i] for name, i in named(rows).items()})
        text = page(rows, numbers, long, sources, _resources(paths), fig_path.name)
        output.publish({out: text, fig_path: figure_png(table, list(named(rows))), **files})
    return {"long": long, "rows": rows, "numbers": numbers, "best": rows.iloc[0], "page": out, "experiments": list(files)}


COMMAND = "calibration"
ORDER = 30
HELP = "the calibration page"


def _floats(text: str, option: str) -> tuple:
    try:
        return tuple(float(h) for h in text.split(","))
    except ValueError:
        raise ReportError(f"{option}: not a comma-separated list of numbers: {text!r}") from None


def arguments(p) -> None:
    p.add_argument("paths", nargs="*", metavar="DIR", help=f"the grid sweep (default {DEFAULT_INPUT})")
    p.add_argument("--out", default=DEFAULT_OUT, help="the page; its figure goes beside it (<stem>_log_ratio.png)")
    p.add_argument("--experiments", help="write calibrated_case{1,2,3}.yaml into this directory")
    p.add_argument("--horizons", default=",".join(f"{h:g}" for h in HORIZONS),
                   help="window ends T to evaluate, comma-separated (default %(default)s)")
    p.add_argument("--starts", default=",".join(f"{h:g}" for h in STARTS),
                   help="window starts to evaluate, comma-separated (default %(default)s)")


def main(args) -> str:
    r = write(args.paths or [DEFAULT_INPUT], args.out, args.experiments, _floats(args.horizons, "--horizons"),
              _floats(args.starts, "--starts"))
    b = describe(r["best"])
    return (f"{r['long']['path'].nunique()} runs, {len(r['rows'])} combinations; best residual {b['residual']} "
            f"(×{b['typical']}) -> {r['page']}")
