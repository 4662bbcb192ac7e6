"""`it2exp-report plot RUN_DIR [--seeds 0,1] [--out plots/]`: one run's picture.

The panels of Figs. 6-8 for any plant: y_i against y_ref,i, e_i = y_i - y_ref,i and u_j, named
and in the units of the trace file; a line per seed (default: the lowest), a diverged run drawn to
its last finite sample. Written as `<case>_<approximator>-<controller>.png` and `.pdf` into --out,
never into the run directory, which it2exp-run keeps for its own files.
"""
from __future__ import annotations

from pathlib import Path
from typing import List

from matplotlib.figure import Figure

from . import Page, ReportError, arg, cfg_get
from .figures import axis_label, finite, names, save, slug
from .frame import find_traces, runs, traces_of
from .output import Output

DEFAULT_OUT = "plots"


PAGE = Page("plot", 80, "one run's outputs, errors and controls (Figs. 6-8 for any plant)", (
    arg("run_dir", metavar="RUN_DIR", help="a run directory of it2exp-run (or its traces.h5)"),
    arg("--seeds", help="comma-separated seeds to draw (default: the lowest seed in the file)"),
    arg("--out", default=DEFAULT_OUT, help=f"output directory (default {DEFAULT_OUT}/)")))


def _seeds(text, available: List[int]) -> List[int]:
    if text is None:
        return available[:1]
    try:
        seeds = [int(s) for s in text.split(",")]
    except ValueError:
        raise ReportError(f"--seeds: not a comma-separated list of integers: {text!r}") from None
    missing = sorted(set(seeds) - set(available))
    if missing:
        raise ReportError(f"--seeds: {', '.join(map(str, missing))} not in the file (its seeds: "
                          f"{', '.join(map(str, available))})")
    return list(dict.fromkeys(seeds))


def figure(rows, traces: List[dict], meta: dict, title: str) -> Figure:
    """Columns outputs | errors | controls, a row per channel; `rows` the runs' frame rows."""
    m, r = traces[0]["y"].shape[1], traces[0]["u"].shape[1]
    out_names, in_names = names(meta, "output_names", m, "y"), names(meta, "input_names", r, "u")
    out_units, in_units = names(meta, "output_units", m), names(meta, "input_units", r)
    fig = Figure(figsize=(13.0, 1.2 + 2.3 * max(m, r)), layout="constrained")
    axes = fig.subplots(max(m, r), 3, squeeze=False)
    for (_, row), run in zip(rows.iterrows(), traces):
        diverged = "" if row["status"] == "ok" else f" (diverged at t = {row['diverged_time']:g} s)"
        label = f"seed {row['seed']}{diverged}"
        for i in range(m):
            axes[i][0].plot(run["t"], finite(run["y"][:, i]), label=label)
            axes[i][1].plot(run["t"], finite(run["y"][:, i] - run["y_ref"][:, i]), label=label)
        for j in range(r):
            axes[j][2].plot(run["t"], finite(run["u"][:, j]), label=label)
    ref = traces[0]
    for i in range(m):
        axes[i][0].plot(ref["t"], finite(ref["y_ref"][:, i]), color="black", linestyle="--", label="reference")
        axes[i][0].set_ylabel(axis_label(out_names[i], out_units[i]))
        axes[i][1].set_ylabel(axis_label(f"e{i + 1} = {out_names[i]} - ref", out_units[i]))
    for j in range(r):
        axes[j][2].set_ylabel(axis_label(in_names[j], in_units[j]))
    panels = ((m, "outputs and reference"), (m, "tracking errors"), (r, "control signals"))
    for column, (count, what) in enumerate(panels):
        axes[0][column].set_title(what, fontsize=9)
        for ax in axes[:count, column]:
            ax.grid(True, alpha=0.3)
            ax.set_xlabel("t [s]")
        for ax in axes[count:, column]:
            ax.set_axis_off()
    axes[0][0].legend(loc="best", fontsize=7)
    fig.suptitle(title, fontsize=10)
    return fig


def build(run_dir, seeds=None):
    """(figure, file stem) of the run in `run_dir` (a directory of one traces.h5, or the file)."""
    found = find_traces([run_dir]) if Path(run_dir).exists() else []
    if len(found) != 1:
        raise ReportError(f"{run_dir}: {'no traces.h5 found' if not found else f'{len(found)} traces.h5 files'}; "
                          "give the directory of one run")
    frame = runs(found)
    rows = frame.set_index("seed").loc[_seeds(seeds, sorted(frame["seed"].tolist()))].reset_index()
    case, approximator, controller = rows.iloc[0][["case", "approximator", "controller"]]
    meta = frame.attrs["files"][str(found[0])]
    title = f"{case}: {approximator} + {controller}, plant {cfg_get(meta['config'], 'plant.name', '?')} ({found[0]})"
    return figure(rows, traces_of(rows), meta, title), slug(f"{case}_{approximator}-{controller}")


def main(args) -> str:
    """`<out>/<stem>.png` and `.pdf` of the run in `args.run_dir`."""
    with Output(dirs=[args.out]) as output:
        files: dict = {}
        fig, stem = build(args.run_dir, args.seeds)
        paths = save(fig, Path(args.out), stem, files)
        output.publish(files)
    return f"{paths['png']} and {paths['pdf'].name}"
