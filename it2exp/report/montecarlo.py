"""Monte Carlo report: per-cell statistics and paired comparisons over seeds.

`it2exp-report montecarlo [DIR ...] [--out reports/montecarlo]` reads every `traces.h5` below
DIR (default experiments/montecarlo, what `make montecarlo` writes) into the runs frame
(`frame.runs`): several files of one cell (seed batches of a cluster sweep) are one cell when
they hold the same config. It writes into --out:

  README.md     the page: setup, resources, the paired comparisons, the per-cell table
  summary.csv   per cell and metric: n, diverged, mean, std, 95 % bootstrap CI of the mean
  paired.csv    per case, comparison and metric: paired differences (b - a) with their CI,
                ratio of means with its CI, share of seeds where b is lower (Wilson CI)
  boxes.png     per case and metric, the distribution over seeds of each of the 4 cells
  paired.png    per case and comparison, the per-seed ratios b/a of each metric

Comparisons, all on the same seeds (a seed fixes the disturbance, the noise, the plant
parameters and x(0) whatever the cell): the paper pair, type-1 [24] (type1 + baseline)
vs IT2 (it2 + iait2f), and each factor alone: the approximator at a fixed controller and
the controller at a fixed approximator. Lower IAE/IAU is better, so "b wins" means b < a.

The page shows the wall time and peak memory that `benchmarks/measure.py` logged for the
sweep in DIR/resources.json. The report never simulates; statistics come from
`it2exp.stats` (deterministic: fixed RNG seed).
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import List, Sequence

import numpy as np
import pandas as pd

from .. import stats
from . import cfg_get
from .cells import CELLS, TYPE1, TYPE2, case_number, cell_name
from .frame import CELL, case_names, cell_runs, config_of, integral_metrics as _metrics, load as frame_load
from .output import Output
from .render import MISSING, interval, md_table, pct, plain_log_ticks, png, render, shown, sig as g

DEFAULT_INPUT = "experiments/montecarlo"
DEFAULT_OUT = "reports/montecarlo"
RESOURCES = "resources.json"
# (id, title, a, b): the difference is b - a; b "wins" a seed when its metric is lower.
COMPARISONS = (
    ("paper_pair", "type-1 [24] -> IT2 IAIT2F (the paper's comparison)", TYPE1, TYPE2),
    ("approximator@iait2f", "approximator type1 -> it2, controller iait2f", ("type1", "iait2f"), TYPE2),
    ("approximator@baseline", "approximator type1 -> it2, controller baseline", TYPE1, ("it2", "baseline")),
    ("controller@it2", "controller baseline -> iait2f, approximator it2", ("it2", "baseline"), TYPE2),
    ("controller@type1", "controller baseline -> iait2f, approximator type1", TYPE1, ("type1", "iait2f")),
)


# --------------------------------------------------------------------------- the frame
def load(paths: Sequence) -> pd.DataFrame:
    """The runs of the study below `paths` (`frame.load`), IAE_i/IAU_i NaN where a run diverged."""
    frame = frame_load(paths)
    frame.loc[frame["status"] != "ok", _metrics(frame)] = np.nan
    return frame


def _cell(frame: pd.DataFrame, case: str, cell) -> pd.DataFrame:
    """One cell's runs indexed by seed (empty if the cell is absent)."""
    return cell_runs(frame, case, cell).set_index("seed")


def _pairs(frame: pd.DataFrame, case: str, a_key, b_key):
    """(a, b) indexed by their common seeds, or None when a cell is absent."""
    a, b = _cell(frame, case, a_key), _cell(frame, case, b_key)
    if a.empty or b.empty:
        return None
    common = a.index.intersection(b.index).sort_values()
    return a.loc[common], b.loc[common]


# --------------------------------------------------------------------------- statistics
def summary_rows(frame: pd.DataFrame, level=stats.DEFAULT_LEVEL, B=stats.DEFAULT_B,
                 seed=stats.DEFAULT_SEED) -> List[dict]:
    rows = []
    for case in case_names(frame):
        for ak in CELLS:
            cell = _cell(frame, case, ak)
            if cell.empty:
                continue
            for metric in _metrics(frame):
                d = stats.describe(cell[metric].to_numpy(), level, B, seed)
                rows.append({"case": case, "approximator": ak[0], "controller": ak[1], "metric": metric,
                             "runs": len(cell), "diverged": int((cell["status"] != "ok").sum()), **d})
    return rows


def paired_rows(frame: pd.DataFrame, level=stats.DEFAULT_LEVEL, B=stats.DEFAULT_B,
                seed=stats.DEFAULT_SEED) -> List[dict]:
    rows = []
    for case in case_names(frame):
        for cid, title, a_key, b_key in COMPARISONS:
            pair = _pairs(frame, case, a_key, b_key)
            if pair is None:
                continue
            a, b = pair
            for metric in _metrics(frame):
                p = stats.paired(a[metric].to_numpy(), b[metric].to_numpy(), level, B, seed)
                rows.append({"case": case, "comparison": cid, "title": title, "a": cell_name(*a_key),
                             "b": cell_name(*b_key), "metric": metric, "seeds_common": len(a), **p})
    return rows


# --------------------------------------------------------------------------- text
def _ci(lo, hi, digits=4) -> str:
    return interval(lo, hi, g, digits)


SUMMARY_FIELDS = ("case", "approximator", "controller", "metric", "runs", "diverged", "n", "n_missing",
                  "mean", "std", "median", "ci_low", "ci_high")
PAIRED_FIELDS = ("case", "comparison", "a", "b", "metric", "seeds_common", "n", "n_dropped", "mean_a", "mean_b",
                 "diff", "diff_low", "diff_high", "ratio", "ratio_low", "ratio_high", "n_wins", "wins",
                 "wins_low", "wins_high", "n_all", "n_a_failed", "n_b_failed", "n_wins_all", "wins_all",
                 "wins_all_low", "wins_all_high")


def _csv(rows: List[dict], fields: Sequence[str]) -> str:
    """The rows' `fields`, floats to 10 decimals: a CSV that diffs cleanly between regenerations."""
    frame = pd.DataFrame(rows, columns=list(fields), dtype=object)
    return frame.map(lambda v: round(v, 10) if isinstance(v, float) else v).to_csv(index=False)


def _paired_table(rows: List[dict]) -> str:
    body = []
    for r in rows:
        body.append([r["case"], r["metric"], g(r["mean_a"]), g(r["mean_b"]),
                     f"{g(r['diff'])} {_ci(r['diff_low'], r['diff_high'])}",
                     f"{g(r['ratio'], 3)} {_ci(r['ratio_low'], r['ratio_high'], 3)}",
                     f"{pct(r['wins'])} [{pct(r['wins_low'])}, {pct(r['wins_high'])}]",
                     f"{r['n']}" + (f" ({r['n_dropped']} dropped)" if r["n_dropped"] else ""),
                     f"{pct(r['wins_all'])} [{pct(r['wins_all_low'])}, {pct(r['wins_all_high'])}]",
                     f"{r['n_a_failed']} / {r['n_b_failed']}"])
    return md_table(["case", "metric", "mean a", "mean b", "b − a [95 % CI]", "b / a [95 % CI]",
                     "b wins [95 % CI]", "pairs", "b wins, diverged = loss [95 % CI]", "diverged a / b"],
                    body, ["l", "l", "r", "r", "r", "r", "r", "r", "r", "r"])


def _summary_table(rows: List[dict], metrics: List[str]) -> str:
    by = {}
    for r in rows:
        by.setdefault((r["case"], r["approximator"], r["controller"]), {})[r["metric"]] = r
    body = []
    for (case, ap, ct), ms in by.items():
        first = next(iter(ms.values()))
        line = [case, f"{ap}+{ct}", f"{first['runs'] - first['diverged']}/{first['runs']}"]
        for m in metrics:
            r = ms.get(m)
            line.append("" if r is None else f"{g(r['mean'])} ± {g(r['std'], 3)} {_ci(r['ci_low'], r['ci_high'])}"
                        f"; median {g(r['median'])}")
        body.append(line)
    return md_table(["case", "cell", "ok runs"] + [f"{m} mean ± std [95 % CI]; median" for m in metrics], body,
                    ["l", "l", "r"] + ["r"] * len(metrics))



def _range(rows, comparison, case) -> str:
    r = [x["ratio"] for x in rows if x["comparison"] == comparison and x["case"] == case and np.isfinite(x["ratio"])]
    return f"{g(min(r), 3)}–{g(max(r), 3)}" if r else MISSING


def headlines(frame: pd.DataFrame, paired: List[dict]) -> List[dict]:
    """Per case: the paper pair's ratios and wins, then what each factor alone changes."""
    out = []
    for case in case_names(frame):
        rows = [r for r in paired if r["case"] == case and r["comparison"] == "paper_pair"]
        if rows:
            out.append({"case": case, "ratios": ", ".join(f"{g(r['ratio'], 3)} ({r['metric']})" for r in rows),
                        "wins": pct(min(r["wins_all"] for r in rows)), "a_fail": rows[0]["n_a_failed"],
                        "b_fail": rows[0]["n_b_failed"], "n": rows[0]["seeds_common"],
                        "approximator": _range(paired, "approximator@iait2f", case),
                        "controller": _range(paired, "controller@type1", case)})
    return out


def _records(log_path: Path):
    """The resources log's records, None without one, "unreadable" for a broken one."""
    if not log_path.is_file():
        return None
    try:
        return json.loads(log_path.read_text())
    except (OSError, ValueError):
        return "unreadable"


def page(frame: pd.DataFrame, summary: List[dict], paired: List[dict], sources: Sequence, resources: Path,
         figures: Sequence[str]) -> str:
    """README.md: templates/montecarlo.md.j2 filled from the frame and the statistics."""
    records = _records(resources)
    listed = records if isinstance(records, list) else []
    simulating = [r for r in listed if r.get("runs_after", 0) > r.get("runs_before", 0)]
    comparisons = [{"id": cid, "title": title, "a": "+".join(a), "b": "+".join(b),
                    "table": _paired_table([r for r in paired if r["comparison"] == cid])}
                   for cid, title, a, b in COMPARISONS if any(r["comparison"] == cid for r in paired)]
    return render(
        "montecarlo.md.j2", c=config_of(frame), get=cfg_get, n_cells=frame.groupby(CELL).ngroups,
        cases=case_names(frame), per_cell=sorted(set(frame.groupby(CELL).size().tolist())),
        seeds=sorted(frame["seed"].unique().tolist()), B=stats.DEFAULT_B, rng_seed=stats.DEFAULT_SEED,
        records=records, shown_records=simulating[-1:] or listed[-1:], log_name=resources.name, log_path=resources,
        headlines=headlines(frame, paired), comparisons=comparisons,
        summary_table=_summary_table(summary, _metrics(frame)), figures=figures, sources=sources)


# --------------------------------------------------------------------------- figures
def boxes_figure(frame: pd.DataFrame):
    from matplotlib.figure import Figure

    cases, metrics = case_names(frame), _metrics(frame)
    fig = Figure(figsize=(3.6 * len(cases), 2.4 * len(metrics)), layout="constrained")
    axes = fig.subplots(len(metrics), len(cases), squeeze=False)
    colors = {TYPE1: "tab:blue", TYPE2: "tab:red"}
    for j, case in enumerate(cases):
        for i, metric in enumerate(metrics):
            ax = axes[i][j]
            data, labels, cols = [], [], []
            for ak in CELLS:
                cell = _cell(frame, case, ak)
                if cell.empty:
                    continue
                v = cell[metric].to_numpy()
                data.append(v[np.isfinite(v)])
                labels.append(f"{ak[0]}\n{ak[1]}")
                cols.append(colors.get(ak, "0.6"))
            if not data:
                continue
            bp = ax.boxplot(data, tick_labels=labels, patch_artist=True, widths=0.6,
                            flierprops=dict(markersize=2))
            for patch, col in zip(bp["boxes"], cols):
                patch.set_facecolor(col)
                patch.set_alpha(0.45)
            _style_box_axis(ax, all(d.size and np.all(d > 0) for d in data), case if i == 0 else None,
                            metric if j == 0 else None)
    return fig


def _style_box_axis(ax, log, title=None, ylabel=None, ylabel_size=None):
    """The shared look of the box-plot panels: log y when asked, small x labels, y grid;
    the title on the top row and the y label on the left column."""
    if log:
        ax.set_yscale("log")
        plain_log_ticks(ax)
    ax.tick_params(axis="x", labelsize=7)
    ax.grid(True, axis="y", alpha=0.3)
    if title is not None:
        ax.set_title(title)
    if ylabel is not None:
        ax.set_ylabel(ylabel, **({} if ylabel_size is None else {"fontsize": ylabel_size}))


def paired_figure(frame: pd.DataFrame):
    from matplotlib.figure import Figure

    cases, metrics = case_names(frame), _metrics(frame)
    comps = [c for c in COMPARISONS if any(_pairs(frame, k, c[2], c[3]) is not None for k in cases)]
    fig = Figure(figsize=(3.6 * len(cases), 2.3 * max(1, len(comps))), layout="constrained")
    axes = fig.subplots(max(1, len(comps)), len(cases), squeeze=False)
    for i, (cid, title, a_key, b_key) in enumerate(comps):
        for j, case in enumerate(cases):
            ax = axes[i][j]
            pair = _pairs(frame, case, a_key, b_key)
            if pair is None:
                ax.set_axis_off()
                continue
            a, b = pair
            data = []
            for m in metrics:
                r = b[m].to_numpy() / a[m].to_numpy()
                data.append(r[np.isfinite(r) & (r > 0)])
            ax.boxplot(data, tick_labels=metrics, widths=0.6, flierprops=dict(markersize=2))
            ax.axhline(1.0, color="k", linewidth=0.8, linestyle="--")
            _style_box_axis(ax, all(d.size for d in data), case if i == 0 else None,
                            f"{cell_name(*b_key)}\n/ {cell_name(*a_key)}" if j == 0 else None, ylabel_size=8)
    return fig


# --------------------------------------------------------------------------- entry point
def write_report(paths: Sequence, out_dir, figures: bool = True) -> dict:
    """Write the Monte Carlo page and its CSVs and figures into `out_dir`; what was written."""
    out = Path(out_dir)
    with Output(dirs=[out]) as output:
        frame = load(paths)
        summary, paired = summary_rows(frame), paired_rows(frame)
        output.publish(_files(frame, summary, paired, paths, out, figures))
    return {"frame": frame, "cells": frame.groupby(CELL).ngroups, "summary": summary, "paired": paired, "out": out}


def _files(frame: pd.DataFrame, summary: List[dict], paired: List[dict], paths: Sequence, out: Path,
           figures: bool) -> dict:
    """The page's files by path: the CSVs, the figures (unless not `figures`) and README.md."""
    files = {out / "summary.csv": _csv(summary, SUMMARY_FIELDS), out / "paired.csv": _csv(paired, PAIRED_FIELDS)}
    figs = []
    if figures:
        files[out / "boxes.png"] = png(boxes_figure(frame))
        files[out / "paired.png"] = png(paired_figure(frame))
        figs = ["boxes.png", "paired.png"]
    roots = [Path(p) for p in paths]
    resources = next((r / RESOURCES for r in roots if (r / RESOURCES).is_file()), roots[0] / RESOURCES)
    cells = frame.assign(n=1).groupby(CELL, sort=False).agg(files=("path", "unique"), n=("n", "sum"))
    order = sorted(cells.index, key=lambda k: (case_number(k[0]) or 0, k))
    sources = [f"{'/'.join(k)}: " + ", ".join(shown(f) for f in cells.loc[k, "files"]) + f" ({cells.loc[k, 'n']} runs)"
               for k in order]
    files[out / "README.md"] = page(frame, summary, paired, sources, resources, figs)
    return files


COMMAND = "montecarlo"
ORDER = 10
HELP = "the Monte Carlo page"


def arguments(p) -> None:
    p.add_argument("paths", nargs="*", metavar="DIR", help=f"Monte Carlo directories (default {DEFAULT_INPUT})")
    p.add_argument("--out", default=DEFAULT_OUT, help=f"output directory (default {DEFAULT_OUT})")
    p.add_argument("--no-figures", action="store_true", help="write the tables and text only")


def main(args) -> str:
    r = write_report(args.paths or [DEFAULT_INPUT], args.out, figures=not args.no_figures)
    return f"{r['cells']} cells, {len(r['paired'])} paired comparisons -> {r['out']}"
