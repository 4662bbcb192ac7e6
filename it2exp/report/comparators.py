"""The extended Table 1: every controller against IAIT2F on the Monte Carlo randomness.

`it2exp-report comparators DIR [--replicas DIR] --out reports/comparators`: summary.csv, comparators.png
and README.md of the cells `make comparators` runs; what each holds, the replicas' classes and the
intervals (`it2exp.stats`): docs/report-beyond.md, "Comparators".

References
----------
J.-J. E. Slotine and W. Li, *Applied Nonlinear Control*, Prentice Hall, 1991, Sect. 9.2.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from ..control.plugins import CONTROLLERS as PLUGINS
from . import NO_FIGURES, Page, ReportError, arg, paper_values
from .cells import TYPE2
from .frame import DIVERGED, cell_stats, config_value, one_config_per_cell, paired_stats, runs as load_runs
from .output import Output
from .render import MISSING, interval, png, render, sig, with_interval
from .replicas import STABLE_THRESHOLD, relative_spread

REFERENCE = TYPE2  # it2 + iait2f: the cell every other one is paired with
# The baseline whose file sets a Ĝ floor (controller.g_min): a reading of [24], not a plug-in.
PROJECTED = "baseline_projected"
METRICS = paper_values.COLUMNS  # IAE_1, IAE_2, IAU_1, IAU_2
CELL = ["case", "controller", "approximator"]


def label(kind: str) -> str:
    """The table's name of a controller: its plug-in's `label` (it2exp.control.plugins), the
    projected baseline's reading, or, for a controller of the user's, its kind."""
    if kind == PROJECTED:
        return "[24] with Ĝ projected (errata 9b)"
    return (PLUGINS[kind].label if kind in PLUGINS else None) or kind


def order(kinds) -> list[str]:
    """The controllers in the table's order: the built-in plug-ins as registered (the projected
    baseline after the baseline), then the user's by name."""
    builtin = [k for kind in PLUGINS for k in ((kind, PROJECTED) if kind == "baseline" else (kind,))]
    return [k for k in builtin if k in set(kinds)] + sorted(set(kinds) - set(builtin))


def load(paths) -> pd.DataFrame:
    """The runs below `paths` (frame.runs), one row each, with the controller option chosen
    (a baseline whose file sets a Ĝ floor, controller.g_min, is `baseline_projected`), one
    config per cell (frame.one_config_per_cell), and IAE = IAE₁ + IAE₂, IAU likewise."""
    frame = load_runs(list(paths))
    if "IAE_2" not in frame or "IAE_3" in frame:
        raise ReportError("the extended table is for the two-output arm (IAE = IAE_1 + IAE_2)")
    projected = (frame.controller == "baseline") & config_value(frame, "controller.g_min").notna()
    frame.loc[projected, "controller"] = PROJECTED
    frame = one_config_per_cell(frame)
    frame.attrs = {}  # the files' metadata (numpy arrays) would break pandas' attrs checks in merge
    return frame.assign(IAE=frame.IAE_1 + frame.IAE_2, IAU=frame.IAU_1 + frame.IAU_2)


def replica_classes(replicas: pd.DataFrame) -> pd.DataFrame:
    """Per cell: replicas, diverged replicas, the largest IAE/IAU relative spread over the replicas that
    finished, and stable (none diverged, the spread below replicas.STABLE_THRESHOLD) or erratic."""
    rows = []
    for key, cell in replicas.groupby(CELL):
        ok, diverged = cell[cell.status == "ok"], int((cell.status != "ok").sum())
        spread = max((relative_spread(ok[m].to_numpy(float)) for m in METRICS), default=np.nan) if len(ok) else np.inf
        rows.append({**dict(zip(CELL, key)), "replicas": len(cell), "replicas_diverged": diverged,
                     "replica_spread": spread,
                     "replica_class": "stable" if diverged == 0 and spread < STABLE_THRESHOLD else "erratic"})
    return pd.DataFrame(rows)


def summarise(runs: pd.DataFrame) -> pd.DataFrame:
    """One row per cell (case, controller, approximator): the runs, the diverged share with its Wilson
    interval (`frame.cell_stats`), the means over the runs that finished with their bootstrap intervals, and
    the paired mean differences dIAE, dIAU against IAIT2F (it2) of the same case over the seeds where both
    finished (`frame.paired_stats`)."""
    measures = METRICS + ("IAE", "IAU")
    s = cell_stats(runs, CELL, measures)
    table = s[CELL + DIVERGED].assign(**{f"{m}{end}": s[f"{m}_{stat}"] for m in measures for end, stat in (
        ("", "mean"), ("_low", "ci_low"), ("_high", "ci_high"))})
    reference = runs[(runs.approximator == REFERENCE[0]) & (runs.controller == REFERENCE[1])]
    lacking = sorted(set(runs.case) - set(reference.case))
    if lacking:
        raise ReportError(f"{lacking[0]}: no it2-iait2f cell, the reference every other cell is paired with")
    paired = []
    for (case, controller, approximator), cell in runs.groupby(CELL, sort=False):
        d = (dict.fromkeys(("IAE", "IAU"), {"diff": np.nan, "diff_low": np.nan, "diff_high": np.nan, "n": len(cell)})
             if (approximator, controller) == REFERENCE else
             paired_stats(reference[reference.case == case], cell, ("IAE", "IAU")))
        ends = ("", "_low", "_high")
        paired.append({"case": case, "controller": controller, "approximator": approximator,
                       **{f"dIAE{e}": d["IAE"][f"diff{e}"] for e in ends}, "paired_seeds": d["IAU"]["n"],
                       **{f"dIAU{e}": d["IAU"][f"diff{e}"] for e in ends}})
    rank = {name: k for k, name in enumerate(order(runs.controller.unique()))}
    return table.merge(pd.DataFrame(paired), on=CELL, validate="one_to_one").sort_values(
        ["case", "controller", "approximator"], ignore_index=True,
        key=lambda c: c.map(rank) if c.name == "controller" else c)


def findings(table: pd.DataFrame) -> list[str]:
    """Sentences computed from the table: which cells beat IAIT2F on both metrics, and what
    the projection of errata 9b changes for the baseline."""
    out = []
    for case, rows in table.groupby("case"):
        reference = rows[(rows.controller == REFERENCE[1]) & (rows.approximator == REFERENCE[0])].iloc[0]
        others = [r for r in rows.itertuples() if (r.approximator, r.controller) != REFERENCE]
        better = [f"{label(r.controller)} ({r.approximator})" for r in others if r.dIAE_high < 0 and r.dIAU_high < 0]
        worse = [f"{label(r.controller)} ({r.approximator})" for r in others if r.dIAE_low > 0 and r.dIAU_low > 0]
        out.append(f"- **{case}.** IAIT2F (it2): IAE {sig(reference.IAE)}, IAU {sig(reference.IAU)}, "
                   f"{reference.diverged} of {reference.runs} diverged. Lower on both (paired 95 % intervals below 0): "
                   f"{', '.join(better) or 'none'}. Higher on both: {', '.join(worse) or 'none'}.")
        for approximator in ("type1", "it2"):
            first = rows[(rows.controller == "baseline") & (rows.approximator == approximator)]
            second = rows[(rows.controller == "baseline_projected") & (rows.approximator == approximator)]
            if len(first) and len(second):
                f, s = first.iloc[0], second.iloc[0]
                out.append(f"  - [24] ({approximator}): diverged {f.diverged}/{f.runs} in the first reading, "
                           f"{s.diverged}/{s.runs} with Ĝ projected; IAE {sig(f.IAE)} → {sig(s.IAE)}, "
                           f"IAU {sig(f.IAU)} → {sig(s.IAU)} (means over the runs that finished).")
    return out


def _replica_mark(row) -> str:
    if "replica_class" not in row or not isinstance(row["replica_class"], str):
        return MISSING
    if row["replica_class"] == "stable":
        return f"stable ({row['replica_spread']:.0e})"
    return f"erratic ({row['replicas_diverged']}/{row['replicas']} div., spread {row['replica_spread']:.2g})"


def shown(table: pd.DataFrame) -> pd.DataFrame:
    """The page's table: per cell the diverged share, the means and the paired differences with
    their intervals, and the replicas' class."""
    return pd.DataFrame({"case": table.case, "controller": table.controller.map(label),
                         "approximator": table.approximator,
                         "diverged": [f"{r.diverged}/{r.runs} {interval(r.diverged_low, r.diverged_high, sig, 2)}"
                                      for r in table.itertuples()],
                         **{name: [with_interval(r, m) for _, r in table.iterrows()] for name, m in zip(
                             ("IAE₁", "IAE₂", "IAU₁", "IAU₂", "ΔIAE", "ΔIAU"), METRICS + ("dIAE", "dIAU"))},
                         "replicas": [_replica_mark(r) for _, r in table.iterrows()]})


def plot(table: pd.DataFrame) -> bytes:
    from matplotlib.figure import Figure  # no pyplot: no global backend, nothing to close
    from matplotlib.ticker import LogLocator, NullFormatter, ScalarFormatter

    cases = sorted(table.case.unique())
    fig = Figure(figsize=(5 * len(cases), 4.6))
    axes = fig.subplots(1, len(cases), squeeze=False)
    style = {name: (f"C{k % 10}", "osDv^PX<>*h"[k % 11]) for k, name in enumerate(order(table.controller.unique()))}
    for ax, case in zip(axes[0], cases):
        for r in table[table.case == case].itertuples():
            if not np.isfinite(r.IAE):
                continue
            colour, marker = style[r.controller]
            ax.errorbar(r.IAE, r.IAU, xerr=[[r.IAE - r.IAE_low], [r.IAE_high - r.IAE]],
                        yerr=[[r.IAU - r.IAU_low], [r.IAU_high - r.IAU]], marker=marker, color=colour,
                        linestyle="none", capsize=3, fillstyle="none" if r.approximator == "type1" else "full",
                        label=f"{label(r.controller)} ({r.approximator})")
        ax.set(xscale="log", yscale="log", xlabel="IAE = IAE₁ + IAE₂", ylabel="IAU = IAU₁ + IAU₂", title=case)
        for axis in (ax.xaxis, ax.yaxis):
            axis.set_major_locator(LogLocator(subs=(1.0, 2.0, 5.0)))
            axis.set_major_formatter(ScalarFormatter())
            axis.set_minor_formatter(NullFormatter())
        ax.grid(True, which="both", alpha=0.3)
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=5, fontsize=8, frameon=False)
    fig.suptitle("Mean over the Monte Carlo seeds that finished, 95 % bootstrap intervals (lower left is better; "
                 "open marks: type-1)")
    fig.tight_layout(rect=(0, 0.12, 1, 1))
    return png(fig)


def write(paths, out: Path, figures: bool = True, replicas=None) -> pd.DataFrame:
    """The page's files of the runs below `paths` into `out`; `replicas`: the same cells' replicas."""
    with Output(dirs=[out]) as output:
        table = summarise(load(paths))
        if replicas:
            table = table.merge(replica_classes(load(replicas)), on=CELL, how="left")
        output.publish(files(table, out, figures))
    return table


def files(table: pd.DataFrame, out, figures: bool = True) -> dict:
    """The page's files by path, from the summary table."""
    out = Path(out)
    written = {out / "summary.csv": table.to_csv(index=False, float_format="%.6g")}
    if figures:
        written[out / "comparators.png"] = plot(table)
    written[out / "README.md"] = render("comparators.md.j2", table=shown(table), findings=findings(table),
                                        figure="comparators.png" if figures else None)
    return written


PAGE = Page("comparators", 50, "the extended Table 1 (make comparators)", (
    arg("paths", nargs="+", metavar="DIR", help="the Monte Carlo cells of every controller"),
    arg("--replicas", nargs="*", metavar="DIR", default=(), help="the same cells as replicas"),
    arg("--out", default="reports/comparators", help="output directory (default reports/comparators)"),
    NO_FIGURES))


def main(args) -> str:
    table = write(args.paths, args.out, figures=not args.no_figures, replicas=args.replicas)
    return f"{len(table)} cells -> {args.out}"
