"""Forensic calibration: which settings and readings of the paper bring our Table 1 to the published one.

    it2exp-report calibration [DIR] [--out reports/calibration.md] [--experiments conf/experiment]

DIR (default experiments/calibration) holds the grid `make calibration` runs; the settings are
calibration.yaml's. The grid, the residual, the readings and what the page reports:
docs/report-beyond.md, "Calibration". It never simulates.
"""
from __future__ import annotations

import itertools
import math
from pathlib import Path
from typing import Dict, Optional, Sequence

import numpy as np
import pandas as pd
import yaml

from .. import stats
from . import Page, ReportError, arg, cfg_get, paper_values
from .cells import SIDES, case_number, side_of
from .frame import find_traces, runs, traces_of
from .montecarlo import resource_records
from .output import Output
from .readings import FEATURES, METRICS, features, window_readings
from .render import png, render, shown, sig as g

DEFAULT_INPUT = "experiments/calibration"
DEFAULT_OUT = "reports/calibration.md"
HORIZONS = (5.0, 10.0, 15.0, 20.0, 25.0, 30.0)
STARTS = (0.0, 0.5, 1.0, 2.0, 5.0)
COLUMNS = paper_values.COLUMNS  # IAE_1, IAE_2, IAU_1, IAU_2
PAPER = np.array([[paper_values.TABLE1[c][s][col] for col in COLUMNS] for c in (1, 2, 3) for s in SIDES])  # (6, 4)
_DATA = yaml.safe_load(Path(__file__).with_name("calibration.yaml").read_text(encoding="utf-8"))
#: each setting: its config key (None when read from the traces), short name, label and our default
SETTINGS: Dict[str, dict] = _DATA["settings"]
DEFAULTS = {k: v["default"] for k, v in SETTINGS.items()}
RUN_SETTINGS = [k for k, v in SETTINGS.items() if v["key"]]
#: the grid of the calibration before the discrete readings: the rest at our defaults
CONTINUOUS: Dict[str, list] = _DATA["continuous"]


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
    frame = frame.assign(case_no=frame["case"].map(case_number),
                         side=[side_of(a, c) for a, c in zip(frame["approximator"], frame["controller"])])
    frame = frame[frame["case_no"].notna() & frame["side"].notna()]
    if frame.empty:
        raise ReportError("no run of the paper's pair (type1+baseline, it2+iait2f) on case 1-3 found")
    config = frame["path"].map(lambda p: files[p]["config"])
    values = {k: config.map(lambda c: cfg_get(c, SETTINGS[k]["key"])).map(_LEVEL.get(k, str)) for k in RUN_SETTINGS}
    values["delta"] = config.map(lambda c: cfg_get(c, "approximator.delta")).astype(float).where(frame.side == "type-2")
    values["baseline"] = values["baseline"].where(frame["side"] == "type-1")
    setting = pd.DataFrame({"case": frame["case_no"].astype(int), "side": frame["side"], **values})
    horizon = config.map(lambda c: cfg_get(c, "sim.horizon")).astype(float)
    parts = []
    for (i, row), run in zip(frame.iterrows(), traces_of(frame)):
        ends = sorted(T for T in horizons if T <= horizon[i] + 1e-9)
        div_t = math.inf if row["status"] == "ok" else row["diverged_time"]
        alive = [T for T in ends if T < div_t]  # diverged before T (or at an unknown time, NaN): inf
        v = np.full((len(METRICS), len(starts), len(ends), 4), np.inf)
        if alive:
            e = window_readings(run["t"], np.abs(run["y"] - run["y_ref"]), starts, alive)
            u = window_readings(run["t"], np.abs(run["u"]), starts, alive)
            v[:, :, :len(alive)] = np.stack([np.concatenate([e[m], u[m]], axis=-1) for m in METRICS])
        if row["status"] == "ok" and horizon[i] in ends:  # ours against the loop's integrals
            stored = row[list(COLUMNS)].to_numpy(dtype=float)
            if not np.allclose(stored, v[0, 0, ends.index(horizon[i])], rtol=1e-9, atol=1e-12):
                raise ReportError(f"{row['path']}: the integrals of its traces differ from its stored metrics {stored}")
        index = pd.MultiIndex.from_product([METRICS, starts, ends], names=["metric", "start", "horizon"])
        part = pd.DataFrame(v.reshape(-1, 4), index=index, columns=COLUMNS).reset_index()
        parts.append(part.assign(**setting.loc[i].to_dict(), path=row["path"]))
    long = pd.concat(parts, ignore_index=True)
    dup = long[long.duplicated(["case", "side", "metric", "start", "horizon"] + RUN_SETTINGS, keep=False)]
    if len(dup):
        raise ReportError(f"{' and '.join(dup['path'].unique()[:2])} are the same grid point")
    return long


# --------------------------------------------------------------------------- the residual grid
def grid(long: pd.DataFrame) -> tuple[pd.DataFrame, np.ndarray]:
    """Every combination with all 6 runs: its settings, residual and features, and our (n, 6, 4) numbers."""
    type1 = long[long["side"] == "type-1"].drop(columns="delta")
    type2 = long[long["side"] == "type-2"].drop(columns="baseline")
    sides = pd.concat([type1.merge(pd.DataFrame({"delta": long["delta"].dropna().unique()}), how="cross"),
                       type2.merge(pd.DataFrame({"baseline": long["baseline"].dropna().unique()}), how="cross")])
    wide = sides.set_index(RUN_SETTINGS + ["start", "horizon", "metric", "case", "side"])[list(COLUMNS)]
    wide = wide.unstack(["case", "side"]).reindex(columns=pd.MultiIndex.from_product([COLUMNS, (1, 2, 3), SIDES]))
    cube = wide.to_numpy().reshape(len(wide), 4, 6).transpose(0, 2, 1)  # (n, rows, columns)
    by = {m: pd.Series(range(len(wide)), index=wide.index).xs(m, level="metric") for m in METRICS}
    base = by[METRICS[0]].index
    pairs = list(itertools.product(METRICS, METRICS))  # (IAE's reading, IAU's)
    numbers = np.concatenate([np.concatenate([cube[by[a].loc[base].to_numpy(), :, :2],
                                              cube[by[b].loc[base].to_numpy(), :, 2:]], axis=-1) for a, b in pairs])
    rows = pd.concat([base.to_frame(index=False).assign(iae=a, iau=b) for a, b in pairs], ignore_index=True)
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
    word = ("well identified" if ratio >= 1.5 and near == 1 else
            "weakly identified" if ratio >= 1.1 else "not identified")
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
            "typical": g(typical(r["residual"]), 3), "features": [k for k in FEATURES if r[k]]}


def _marks(level, best, default) -> str:
    marks = [m for m, on in (("best", level == best), ("default", level == default)) if on]
    return _level(level) + (f" ({', '.join(marks)})" if marks else "")


def _markdown(frame: pd.DataFrame, right: int) -> str:
    """`frame` as a Markdown table, its last `right` columns right-aligned."""
    align = ["left"] * (frame.shape[1] - right) + ["right"] * right
    return frame.to_markdown(index=False, disable_numparse=True, **({"colalign": align} if right else {}))


def _top(rows: pd.DataFrame, n: int = 10) -> str:
    top = rows.head(n).assign(rank=range(1, n + 1))[["rank"] + list(SETTINGS) + ["residual"] + list(FEATURES)]
    top = top.assign(typical=top["residual"].map(lambda r: g(typical(r), 3)), residual=top["residual"].map(g),
                     **{k: top[k].map({True: "✓", False: "✗"}) for k in FEATURES},
                     **{k: top[k].map(_level) for k in SETTINGS})
    return _markdown(top.rename(columns={**{k: f"({k})" for k in FEATURES},
                                         **{k: v["short"] for k, v in SETTINGS.items()}}), 0)


def _numbers(named: Dict[str, np.ndarray]) -> pd.DataFrame:
    """Table 1 long: case, side, column, paper, and ours and ours/paper at each named combination."""
    index = pd.MultiIndex.from_product([(1, 2, 3), SIDES, COLUMNS], names=["case", "side", "column"])
    out = pd.DataFrame({"paper": [paper_values.printed(*i) for i in index]}, index=index)
    for name, x in named.items():
        out[f"{name}: ours"] = x.ravel()
        out[f"{name}: ours/paper"] = x.ravel() / PAPER.ravel()
    return out


def log_ratio_figure(table: pd.DataFrame, names: Sequence[str]):
    """log(ours/paper) of the 24 numbers at each named combination, grouped bars."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(12.0, 4.2), layout="constrained")
    ax = fig.subplots()
    x, width = np.arange(len(table)), 0.8 / len(names)
    for k, name in enumerate(names):
        ax.bar(x + (k - (len(names) - 1) / 2) * width, np.log(table[f"{name}: ours/paper"].astype(float)), width,
               label=name)
    ax.axhline(0.0, color="black", linewidth=0.8)
    ax.set_xticks(x, [f"{c} {s} {col}" for c, s, col in table.index], rotation=90, fontsize=7)
    ax.set_ylabel("log(ours / paper)")
    ax.legend(fontsize=8)
    ax.grid(True, axis="y", alpha=0.3)
    return fig


def named(rows: pd.DataFrame) -> Dict[str, int]:
    """The rows of our defaults (when in the grid), of the best of the continuous grid alone, and the best."""
    default = np.flatnonzero(_at(rows, {k: [v] for k, v in DEFAULTS.items()}))
    return {**({"defaults": int(default[0])} if len(default) else {}),
            "continuous best": int(np.flatnonzero(_at(rows, CONTINUOUS))[0]), "best": 0}


def page(rows: pd.DataFrame, long: pd.DataFrame, table: pd.DataFrame, sources: str, resources: Optional[dict],
         figure: str) -> str:
    """calibration.md: templates/calibration.md.j2 filled from the grid and `table` (`_numbers`)."""
    at, b = named(rows), rows.iloc[0]
    shown_table = table.assign(**{c: table[c].map(lambda v: g(v, 3 if "/" in c else 4)) for c in table.columns[1:]})
    profiles = {k: slice_and_profile(rows, b, k) for k in SETTINGS}
    settings = [{"label": SETTINGS[k]["label"], "slice": identifiability(p["slice"]),
                 "profile": identifiability(p["profile"]), "table": _markdown(pd.DataFrame({
                     "level": [_marks(lv, b[k], DEFAULTS[k]) for lv in p.index], "slice residual": p["slice"].map(g),
                     "profile residual": p["profile"].map(g)}), 2)} for k, p in profiles.items()]
    finite = rows[np.isfinite(rows["residual"])]
    subsets = [keys for size in range(1, len(FEATURES) + 1) for keys in itertools.combinations(FEATURES, size)]
    hits = {keys: finite[finite[list(keys)].all(axis=1)] for keys in subsets}  # each feature, then each set of them
    return render("calibration.md.j2", combos={name: describe(rows.iloc[i]) for name, i in at.items()},
                  short={k: v["short"] for k, v in SETTINGS.items()}, features=FEATURES, n_rows=len(rows),
                  reproduced=[{"subset": keys, "count": len(hit), "best": describe(hit.iloc[0]) if len(hit) else None}
                              for keys, hit in hits.items()], n_finite=len(finite), n_runs=long["path"].nunique(),
                  n_diverged=long.loc[np.isinf(long["IAE_1"]), "path"].nunique(),  # (an empty window is NaN)
                  levels={v["label"]: ", ".join(map(_level, sorted(rows[k].unique()))) for k, v in SETTINGS.items()},
                  top=_top(rows), numbers=_markdown(shown_table.reset_index(), len(shown_table.columns)),
                  settings=settings, resources=resources, figure=figure, sources=sources,
                  ratio=g(rows.iloc[at["continuous best"]]["residual"] / b["residual"], 3))


def write(paths: Sequence, out, experiments: Optional[str] = None, horizons: Sequence[float] = HORIZONS,
          starts: Sequence[float] = STARTS) -> dict:
    """The page, its figure (<stem>_log_ratio.png) and, into `experiments`, calibrated_case{1,2,3}.yaml:
    the best combination as named experiments (templates/calibrated_case.yaml.j2), never the default."""
    out = Path(out)
    fig_path = out.with_name(out.stem + "_log_ratio.png")
    experiment_files = [Path(experiments) / f"calibrated_case{c}.yaml" for c in (1, 2, 3)] if experiments else []
    with Output(files=[out, fig_path] + experiment_files) as output:
        long = load(paths, horizons, starts)
        rows, numbers = grid(long)
        if rows.empty:
            raise ReportError("no complete grid combination (every case and side at one setting) found")
        b = rows.iloc[0]
        centres = ", ".join(f"{c:g}" for c in np.linspace(-b["spread"], b["spread"], 7))
        files = {path: render("calibrated_case.yaml.j2", case=case, b=describe(b), raw=b, centres=centres) + "\n"
                 for case, path in zip((1, 2, 3), experiment_files)}
        table = _numbers({name: numbers[i] for name, i in named(rows).items()})
        _, simulating = resource_records(Path(paths[0]) / "resources.json")
        text = page(rows, long, table, ", ".join(f"`{shown(Path(p))}`" for p in paths),
                    simulating[-1] if simulating else None, fig_path.name)
        output.publish({out: text, fig_path: png(log_ratio_figure(table, list(named(rows))), dpi=110), **files})
    return {"long": long, "rows": rows, "numbers": numbers, "best": b, "page": out, "experiments": list(files)}


def _floats(text: str, option: str) -> tuple:
    try:
        return tuple(float(h) for h in text.split(","))
    except ValueError:
        raise ReportError(f"{option}: not a comma-separated list of numbers: {text!r}") from None


PAGE = Page("calibration", 30, "the calibration page", (
    arg("paths", nargs="*", metavar="DIR", help=f"the grid sweep (default {DEFAULT_INPUT})"),
    arg("--out", default=DEFAULT_OUT, help="the page; its figure goes beside it (<stem>_log_ratio.png)"),
    arg("--experiments", help="write calibrated_case{1,2,3}.yaml into this directory"),
    arg("--horizons", default=",".join(f"{h:g}" for h in HORIZONS),
        help="window ends T to evaluate, comma-separated (default %(default)s)"),
    arg("--starts", default=",".join(f"{h:g}" for h in STARTS),
        help="window starts to evaluate, comma-separated (default %(default)s)")))


def main(args) -> str:
    r = write(args.paths or [DEFAULT_INPUT], args.out, args.experiments, _floats(args.horizons, "--horizons"),
              _floats(args.starts, "--starts"))
    b = describe(r["best"])
    return (f"{r['long']['path'].nunique()} runs, {len(r['rows'])} combinations; best residual {b['residual']} "
            f"(×{b['typical']}) -> {r['page']}")
