"""Monte Carlo report: per-cell statistics and paired comparisons over seeds.

`it2exp-report montecarlo [DIR ...] [--out reports/montecarlo]`: the page, its CSVs and figures of the
`traces.h5` below DIR (default experiments/montecarlo, `make montecarlo`); what each file holds, the
comparisons and the statistics (`it2exp.stats`): docs/report-beyond.md, "Monte Carlo".
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import List, Sequence

import numpy as np
import pandas as pd

from .. import stats
from . import NO_FIGURES, Page, arg, cfg_get
from .cells import CELLS, TYPE1, TYPE2, case_number, cell_name
from .frame import (CELL, case_names, cell_runs, cell_stats, config_of, integral_metrics as _metrics,
                    load as frame_load, paired_runs, paired_stats)
from .output import Output
from .render import MISSING, interval, pct, plain_log_ticks, png, render, shown, sig as g, table, with_interval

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


# --------------------------------------------------------------------------- statistics
def summary_rows(frame: pd.DataFrame, **bootstrap) -> List[dict]:
    """Per case, cell (cells.CELLS) and metric: the runs, the diverged ones and `stats.describe` over the
    seeds (`frame.cell_stats`)."""
    s = cell_stats(frame, CELL, _metrics(frame), **bootstrap).set_index(CELL)
    cells = s.loc[[k for k in ((case, *ak) for case in case_names(frame) for ak in CELLS) if k in s.index]]
    return [{"case": case, "approximator": a, "controller": c, "metric": m, "runs": r["runs"],
             "diverged": r["diverged"], **{k: r[f"{m}_{k}"] for k in DESCRIBED}}
            for (case, a, c), r in zip(cells.index, cells.to_dict("records")) for m in _metrics(frame)]


def comparison_cells(frame: pd.DataFrame) -> dict:
    """{(case, comparison): (a's runs, b's runs)} of each COMPARISONS entry whose two cells the case
    has, case by case in the frame's order."""
    found = {(case, c): (cell_runs(frame, case, c[2]), cell_runs(frame, case, c[3]))
             for case in case_names(frame) for c in COMPARISONS}
    return {key: (a, b) for key, (a, b) in found.items() if len(a) and len(b)}


def paired_rows(frame: pd.DataFrame, **bootstrap) -> List[dict]:
    """Per case, comparison and metric: `frame.paired_stats` of b against a over their common seeds."""
    return [{"case": case, "comparison": cid, "title": title, "a": cell_name(*a_key), "b": cell_name(*b_key),
             "metric": m, "seeds_common": p["n"] + p["n_dropped"], **p}  # the pairs stats.paired was given
            for (case, (cid, title, a_key, b_key)), (a, b) in comparison_cells(frame).items()
            for m, p in paired_stats(a, b, _metrics(frame), **bootstrap).items()]


# --------------------------------------------------------------------------- text
DESCRIBED = ("n", "n_missing", "mean", "std", "median", "ci_low", "ci_high")  # of stats.describe
SUMMARY_FIELDS = ("case", "approximator", "controller", "metric", "runs", "diverged") + DESCRIBED
PAIRED_FIELDS = ("case", "comparison", "a", "b", "metric", "seeds_common", "n", "n_dropped", "mean_a", "mean_b",
                 "diff", "diff_low", "diff_high", "ratio", "ratio_low", "ratio_high", "n_wins", "wins",
                 "wins_low", "wins_high", "n_all", "n_a_failed", "n_b_failed", "n_wins_all", "wins_all",
                 "wins_all_low", "wins_all_high")


def _csv(rows: List[dict], fields: Sequence[str]) -> str:
    """The rows' `fields`, floats to 10 decimals: a CSV that diffs cleanly between regenerations."""
    frame = pd.DataFrame(rows, columns=list(fields), dtype=object)
    return frame.map(lambda v: round(v, 10) if isinstance(v, float) else v).to_csv(index=False)


def _paired_table(rows: List[dict]) -> str:
    def share(r, key):  # a share with its interval, both ends printed even when missing
        return f"{pct(r[key])} [{pct(r[f'{key}_low'])}, {pct(r[f'{key}_high'])}]"
    return table(pd.DataFrame([{
        "case": r["case"], "metric": r["metric"], "mean a": g(r["mean_a"]), "mean b": g(r["mean_b"]),
        "b − a [95 % CI]": with_interval(r, "diff"), "b / a [95 % CI]": with_interval(r, "ratio", 3),
        "b wins [95 % CI]": share(r, "wins"),
        "pairs": f"{r['n']}" + (f" ({r['n_dropped']} dropped)" if r["n_dropped"] else ""),
        "b wins, diverged = loss [95 % CI]": share(r, "wins_all"),
        "diverged a / b": f"{r['n_a_failed']} / {r['n_b_failed']}"}
        for r in rows]), "llrrrrrrrr")


def _summary_table(rows: List[dict], metrics: List[str]) -> str:
    s = pd.DataFrame(rows)
    s = s.assign(ok=(s.runs - s.diverged).astype(str) + "/" + s.runs.astype(str), text=[
        f"{g(r.mean)} ± {g(r.std, 3)} {interval(r.ci_low, r.ci_high, g, 4)}; median {g(r.median)}"
        for r in s.itertuples()])
    wide = s.pivot_table(index=["case", "approximator", "controller", "ok"], columns="metric", values="text",
                         aggfunc="first", sort=False).reindex(columns=metrics)
    cell = wide.index.to_frame(index=False)
    head = pd.DataFrame({"case": cell.case, "cell": cell.approximator + "+" + cell.controller, "ok runs": cell.ok})
    wide.columns = [f"{m} mean ± std [95 % CI]; median" for m in metrics]
    return table(pd.concat([head, wide.reset_index(drop=True)], axis=1), "llr" + "r" * len(metrics))


def headlines(frame: pd.DataFrame, paired: List[dict]) -> List[dict]:
    """Per case: the paper pair's ratios and wins, then the range of the ratios each factor alone gives."""
    def span(case, comparison) -> str:
        r = [x["ratio"] for x in paired if (x["comparison"], x["case"]) == (comparison, case)]
        r = [v for v in r if np.isfinite(v)]
        return f"{g(min(r), 3)}–{g(max(r), 3)}" if r else MISSING
    pairs = {c: [r for r in paired if (r["case"], r["comparison"]) == (c, "paper_pair")] for c in case_names(frame)}
    return [{"case": case, "ratios": ", ".join(f"{g(r['ratio'], 3)} ({r['metric']})" for r in rows),
             "wins": pct(min(r["wins_all"] for r in rows)), "a_fail": rows[0]["n_a_failed"],
             "b_fail": rows[0]["n_b_failed"], "n": rows[0]["seeds_common"],
             "approximator": span(case, "approximator@iait2f"), "controller": span(case, "controller@type1")}
            for case, rows in pairs.items() if rows]


def resource_records(log_path: Path):
    """The resources log's records (None without one, "unreadable" for a broken one) and those that simulated runs
    (benchmarks/measure.py writes it)."""
    try:
        records = json.loads(log_path.read_text()) if log_path.is_file() else None
    except (OSError, ValueError):
        records = "unreadable"
    listed = records if isinstance(records, list) else []
    return records, [r for r in listed if r.get("runs_after", 0) > r.get("runs_before", 0)]


# --------------------------------------------------------------------------- figures
def _boxes(ax, data, labels, title, log, one=False, **style):
    """One box-plot panel (`one`: a dashed line at 1, drawn before the log scale as it widens the limits): log y
    when asked, small x labels, y grid, the title where given."""
    bp = ax.boxplot(data, tick_labels=labels, widths=0.6, flierprops=dict(markersize=2), **style)
    if one:
        ax.axhline(1.0, color="k", linewidth=0.8, linestyle="--")
    if log:
        ax.set_yscale("log")
        plain_log_ticks(ax)
    ax.tick_params(axis="x", labelsize=7)
    ax.grid(True, axis="y", alpha=0.3)
    if title is not None:
        ax.set_title(title)
    return bp


def boxes_figure(frame: pd.DataFrame):
    """Per metric and case, a box per cell of its values over the seeds (`frame` as `load` gives it:
    a diverged run's values missing)."""
    from matplotlib.figure import Figure

    cases, metrics = case_names(frame), _metrics(frame)
    fig = Figure(figsize=(3.6 * len(cases), 2.4 * len(metrics)), layout="constrained")
    axes = fig.subplots(len(metrics), len(cases), squeeze=False)
    colors = {TYPE1: "tab:blue", TYPE2: "tab:red"}
    for j, case in enumerate(cases):
        cells = {ak: cell for ak in CELLS if not (cell := cell_runs(frame, case, ak)).empty}
        for i, metric in enumerate(metrics):
            if not cells:
                continue
            data = [c[metric][np.isfinite(c[metric])].to_numpy() for c in cells.values()]
            bp = _boxes(axes[i][j], data, [f"{a}\n{c}" for a, c in cells], case if i == 0 else None,
                        all(d.size and np.all(d > 0) for d in data), patch_artist=True)
            for patch, ak in zip(bp["boxes"], cells):
                patch.set_facecolor(colors.get(ak, "0.6"))
                patch.set_alpha(0.45)
            if j == 0:
                axes[i][j].set_ylabel(metric)
    return fig


def paired_figure(frame: pd.DataFrame):
    """Per comparison and case, a box per metric of b / a seed by seed (`frame.paired_runs`); a
    comparison with a cell absent in a case leaves that panel blank."""
    from matplotlib.figure import Figure

    cases, metrics = case_names(frame), _metrics(frame)
    pairs = {(case, c[0]): paired_runs(a, b, metrics) for (case, c), (a, b) in comparison_cells(frame).items()}
    comps = [c for c in COMPARISONS if any((k, c[0]) in pairs for k in cases)]
    fig = Figure(figsize=(3.6 * len(cases), 2.3 * max(1, len(comps))), layout="constrained")
    axes = fig.subplots(max(1, len(comps)), len(cases), squeeze=False)
    for i, (cid, title, a_key, b_key) in enumerate(comps):
        for j, case in enumerate(cases):
            if (case, cid) not in pairs:  # a cell of the comparison absent in this case
                axes[i][j].set_axis_off()
                continue
            a, b = pairs[case, cid]
            ratios = [(b[m] / a[m]).to_numpy() for m in metrics]
            data = [r[np.isfinite(r) & (r > 0)] for r in ratios]
            _boxes(axes[i][j], data, metrics, case if i == 0 else None, all(d.size for d in data), one=True)
            if j == 0:
                axes[i][j].set_ylabel(f"{cell_name(*b_key)}\n/ {cell_name(*a_key)}", fontsize=8)
    return fig


# --------------------------------------------------------------------------- entry point
def write_report(paths: Sequence, out_dir, figures: bool = True) -> dict:
    """The page README.md (templates/montecarlo.md.j2), its CSVs and its figures into `out_dir`."""
    out, roots = Path(out_dir), [Path(p) for p in paths]
    with Output(dirs=[out]) as output:
        frame = load(paths)
        summary, paired = summary_rows(frame), paired_rows(frame)
        files = {out / "summary.csv": _csv(summary, SUMMARY_FIELDS), out / "paired.csv": _csv(paired, PAIRED_FIELDS)}
        figs = ["boxes.png", "paired.png"] if figures else []
        files.update({out / name: png(draw(frame)) for name, draw in zip(figs, (boxes_figure, paired_figure))})
        resources = next((r / RESOURCES for r in roots if (r / RESOURCES).is_file()), roots[0] / RESOURCES)
        records, simulating = resource_records(resources)
        cells = frame.assign(n=1).groupby(CELL, sort=False).agg(files=("path", "unique"), n=("n", "sum"))
        sources = [f"{'/'.join(k)}: {', '.join(shown(f) for f in cells.loc[k, 'files'])} ({cells.loc[k, 'n']} runs)"
                   for k in sorted(cells.index, key=lambda k: (case_number(k[0]) or 0, k))]
        comparisons = [{"id": cid, "title": title, "a": "+".join(a), "b": "+".join(b),
                        "table": _paired_table([r for r in paired if r["comparison"] == cid])}
                       for cid, title, a, b in COMPARISONS if any(r["comparison"] == cid for r in paired)]
        files[out / "README.md"] = render(
            "montecarlo.md.j2", c=config_of(frame), get=cfg_get, n_cells=frame.groupby(CELL).ngroups,
            cases=case_names(frame), per_cell=sorted(set(frame.groupby(CELL).size().tolist())),
            seeds=sorted(frame["seed"].unique().tolist()), B=stats.DEFAULT_B, rng_seed=stats.DEFAULT_SEED,
            records=records, shown_records=simulating[-1:] or (records[-1:] if isinstance(records, list) else []),
            log_name=resources.name, log_path=resources, headlines=headlines(frame, paired), comparisons=comparisons,
            summary_table=_summary_table(summary, _metrics(frame)), figures=figs, sources=sources)
        output.publish(files)
    return {"frame": frame, "cells": frame.groupby(CELL).ngroups, "summary": summary, "paired": paired, "out": out}


PAGE = Page("montecarlo", 10, "the Monte Carlo page", (
    arg("paths", nargs="*", metavar="DIR", help=f"Monte Carlo directories (default {DEFAULT_INPUT})"),
    arg("--out", default=DEFAULT_OUT, help=f"output directory (default {DEFAULT_OUT})"),
    NO_FIGURES))


def main(args) -> str:
    r = write_report(args.paths or [DEFAULT_INPUT], args.out, figures=not args.no_figures)
    return f"{r['cells']} cells, {len(r['paired'])} paired comparisons -> {r['out']}"
