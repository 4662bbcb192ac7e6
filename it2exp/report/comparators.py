"""The extended Table 1: every controller against IAIT2F on the Monte Carlo randomness.

`it2exp-report comparators DIR --out reports/comparators` reads the cells
DIR/<case>/<approximator>-<controller option>/metrics.csv that `make comparators` writes
(cases 1–3 × IAIT2F, the two readings of [24] (errata 9, 9b), PD, computed torque and
Slotine–Li and sliding mode, each on the same seeds of conf/experiment/montecarlo.yaml) and writes:

- summary.csv: per cell, the share of diverged runs with its Clopper–Pearson 95 % interval,
  the mean of IAE₁, IAE₂, IAU₁, IAU₂ over the runs that finished with its 95 % percentile
  bootstrap interval, and the paired difference of IAE = IAE₁ + IAE₂ and IAU = IAU₁ + IAU₂
  against IAIT2F (it2-iait2f of the same case) over the seeds where both finished;
- comparators.png: per case, IAE against IAU for every cell, with the intervals as bars;
- README.md: the table and what it shows, every sentence computed from summary.csv.

With --replicas DIR (the same cells run as 32 replicas whose x(0) moves by 1e-12,
conf/perturbation/replicas.yaml), each cell is also classified as `make reproduce`
classifies Table 1's: stable when no replica diverged and every IAE/IAU relative spread is
below STABLE_THRESHOLD, erratic otherwise (it2exp/report/replicas.py).

Intervals: scipy.stats.bootstrap (method="percentile", 2000 resamples, a fixed seed, so the
page regenerates byte for byte) and scipy.stats.binomtest(...).proportion_ci.

References
----------
J.-J. E. Slotine and W. Li, *Applied Nonlinear Control*, Prentice Hall, 1991, Sect. 9.2.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import pandas as pd
from scipy import stats

from . import atomic_write_text
from .replicas import STABLE_THRESHOLD, relative_spread

PROG = "it2exp-report comparators"
REFERENCE = ("it2", "iait2f")  # the cell every other one is paired with
# (option, label) in the order of the table; the option is the cell directory's suffix.
CONTROLLERS = {
    "iait2f": "IAIT2F (40)–(47)",
    "baseline": "[24], first reading (errata 9)",
    "baseline_projected": "[24] with Ĝ projected (errata 9b)",
    "pd": "PD (K_C gains)",
    "computed_torque": "computed torque (exact model)",
    "slotine_li": "Slotine–Li adaptive",
    "sliding_mode": "sliding mode (boundary layer)",
}
METRICS = ("IAE_1", "IAE_2", "IAU_1", "IAU_2")
LEVEL = 0.95
RESAMPLES = 2000
SEED = 20261217


class ComparatorError(ValueError):
    """The input directory does not hold the cells of the page."""


def load(root: Path) -> pd.DataFrame:
    """One row per run: case, approximator, controller (the option), seed, status and the
    metrics of DIR/<case>/<approximator>-<controller>/metrics.csv."""
    frames = []
    for path in sorted(root.glob("*/*-*/metrics.csv")):
        approximator, controller = path.parent.name.split("-", 1)
        if controller not in CONTROLLERS:
            continue
        frame = pd.read_csv(path)
        frames.append(frame.assign(case=path.parent.parent.name, approximator=approximator, controller=controller))
    if not frames:
        raise ComparatorError(f"{root}: no <case>/<approximator>-<controller>/metrics.csv of the controllers "
                              f"{', '.join(CONTROLLERS)} (run `make comparators`)")
    runs = pd.concat(frames, ignore_index=True)
    return runs.assign(IAE=runs.IAE_1 + runs.IAE_2, IAU=runs.IAU_1 + runs.IAU_2)


def _mean_interval(values: np.ndarray) -> tuple:
    values = values[np.isfinite(values)]
    if values.size < 2:
        return (float(values.mean()) if values.size else np.nan, np.nan, np.nan)
    ci = stats.bootstrap((values,), np.mean, confidence_level=LEVEL, n_resamples=RESAMPLES, method="percentile",
                         random_state=np.random.default_rng(SEED)).confidence_interval
    return float(values.mean()), float(ci.low), float(ci.high)


def _paired_interval(reference: np.ndarray, other: np.ndarray) -> tuple:
    both = np.isfinite(reference) & np.isfinite(other)
    a, b = reference[both], other[both]
    if a.size < 2:
        return (np.nan, np.nan, np.nan, int(a.size))
    ci = stats.bootstrap((a, b), lambda a, b, axis: np.mean(b - a, axis=axis), paired=True, vectorized=True,
                         confidence_level=LEVEL, n_resamples=RESAMPLES, method="percentile",
                         random_state=np.random.default_rng(SEED)).confidence_interval
    return float(np.mean(b - a)), float(ci.low), float(ci.high), int(a.size)


def replica_classes(replicas: pd.DataFrame) -> pd.DataFrame:
    """Per cell: replicas, diverged replicas, the largest IAE/IAU relative spread over the
    replicas that finished, and stable/erratic (see the module docstring)."""
    rows = []
    for (case, controller, approximator), cell in replicas.groupby(["case", "controller", "approximator"]):
        ok = cell[cell.status == "ok"]
        spread = max((relative_spread(ok[m].to_numpy(float)) for m in METRICS), default=np.nan) if len(ok) else np.inf
        diverged = int((cell.status != "ok").sum())
        rows.append({"case": case, "controller": controller, "approximator": approximator,
                     "replicas": len(cell), "replicas_diverged": diverged, "replica_spread": spread,
                     "replica_class": "stable" if diverged == 0 and spread < STABLE_THRESHOLD else "erratic"})
    return pd.DataFrame(rows)


def summarise(runs: pd.DataFrame) -> pd.DataFrame:
    """One row per cell (case, controller, approximator): see the module docstring."""
    rows = []
    order = {name: k for k, name in enumerate(CONTROLLERS)}
    for (case, controller, approximator), cell in runs.groupby(["case", "controller", "approximator"]):
        cell = cell.sort_values("seed")
        ok = cell.status == "ok"
        diverged = int((~ok).sum())
        share = stats.binomtest(diverged, len(cell)).proportion_ci(LEVEL, method="exact")
        row = {"case": case, "controller": controller, "approximator": approximator, "runs": len(cell),
               "diverged": diverged, "diverged_share": diverged / len(cell),
               "diverged_low": share.low, "diverged_high": share.high}
        for metric in METRICS + ("IAE", "IAU"):
            row[metric], row[f"{metric}_low"], row[f"{metric}_high"] = _mean_interval(cell[metric].to_numpy(float))
        reference = runs[(runs.case == case) & (runs.approximator == REFERENCE[0]) & (runs.controller == REFERENCE[1])]
        paired = cell.merge(reference[["seed", "IAE", "IAU"]], on="seed", suffixes=("", "_reference"))
        for metric in ("IAE", "IAU"):
            (row[f"d{metric}"], row[f"d{metric}_low"], row[f"d{metric}_high"],
             row["paired_seeds"]) = (np.nan, np.nan, np.nan, len(cell)) if (approximator, controller) == REFERENCE \
                else _paired_interval(paired[f"{metric}_reference"].to_numpy(float), paired[metric].to_numpy(float))
        row["order"] = order[controller]
        rows.append(row)
    table = pd.DataFrame(rows).sort_values(["case", "order", "approximator"])
    return table.drop(columns="order").reset_index(drop=True)


def _number(value: float) -> str:
    if not np.isfinite(value):
        return "—"
    digits = 3 if abs(value) < 10 else (1 if abs(value) < 1000 else 0)
    return f"{value:.{digits}f}"


def _with_interval(row, metric: str) -> str:
    if not np.isfinite(row[metric]):
        return "—"
    return f"{_number(row[metric])} [{_number(row[f'{metric}_low'])}, {_number(row[f'{metric}_high'])}]"


def _dominates(row, reference) -> bool:
    """Lower IAE and lower IAU than the reference, each paired interval below 0."""
    return bool(row.dIAE_high < 0 and row.dIAU_high < 0)


def findings(table: pd.DataFrame) -> list[str]:
    """Sentences computed from the table: which cells beat IAIT2F on both metrics, and what
    the projection of errata 9b changes for the baseline."""
    out = []
    for case, rows in table.groupby("case"):
        reference = rows[(rows.controller == REFERENCE[1]) & (rows.approximator == REFERENCE[0])].iloc[0]
        better = [f"{CONTROLLERS[r.controller]} ({r.approximator})" for r in rows.itertuples()
                  if (r.controller, r.approximator) != REFERENCE and r.dIAE_high < 0 and r.dIAU_high < 0]
        worse = [f"{CONTROLLERS[r.controller]} ({r.approximator})" for r in rows.itertuples()
                 if (r.controller, r.approximator) != REFERENCE and r.dIAE_low > 0 and r.dIAU_low > 0]
        out.append(f"- **{case}.** IAIT2F (it2): IAE {_number(reference.IAE)}, IAU {_number(reference.IAU)}, "
                   f"{reference.diverged} of {reference.runs} diverged. Lower on both (paired 95 % intervals below 0): "
                   f"{', '.join(better) or 'none'}. Higher on both: {', '.join(worse) or 'none'}.")
        for approximator in ("type1", "it2"):
            first = rows[(rows.controller == "baseline") & (rows.approximator == approximator)]
            second = rows[(rows.controller == "baseline_projected") & (rows.approximator == approximator)]
            if len(first) and len(second):
                f, s = first.iloc[0], second.iloc[0]
                out.append(f"  - [24] ({approximator}): diverged {f.diverged}/{f.runs} in the first reading, "
                           f"{s.diverged}/{s.runs} with Ĝ projected; IAE {_number(f.IAE)} → {_number(s.IAE)}, "
                           f"IAU {_number(f.IAU)} → {_number(s.IAU)} (means over the runs that finished).")
    return out


def _replica_mark(row) -> str:
    if "replica_class" not in row or not isinstance(row["replica_class"], str):
        return "—"
    if row["replica_class"] == "stable":
        return f"stable ({row['replica_spread']:.0e})"
    return f"erratic ({row['replicas_diverged']}/{row['replicas']} div., spread {row['replica_spread']:.2g})"


def markdown(table: pd.DataFrame, figure: str | None) -> str:
    lines = [
        "# Extended Table 1: the comparators",
        "",
        "Generated by `make comparators` (`it2exp-report comparators`, it2exp/report/comparators.py) "
        "from the Monte Carlo cells (conf/experiment/montecarlo.yaml: band-limited d(t), noise on y, ±10 % "
        "payload parameters, x(0) perturbed, drawn per seed; the same seeds in every cell, so differences are "
        "paired). Means over the runs that finished, with 95 % percentile bootstrap intervals; the diverged "
        "share with its Clopper–Pearson 95 % interval; ΔIAE, ΔIAU: the paired mean difference against IAIT2F "
        "(it2) of the same case, IAE = IAE₁ + IAE₂ and IAU = IAU₁ + IAU₂, over the seeds where both finished "
        "(negative: lower than IAIT2F). The controllers and their gains: README.md, \"Composing a run\"; "
        "computed torque uses the nominal parameters, so the ±10 % payload is the error of its model. "
        "Replicas: the cell without the Monte Carlo randomness, run as 32 replicas with x(0) moved by 1e-12, "
        "classified as Table 1's cells are (stable: the largest IAE/IAU relative spread; erratic: diverged "
        "replicas and the spread of the rest).",
        "",
        "| case | controller | approximator | diverged | IAE₁ | IAE₂ | IAU₁ | IAU₂ | ΔIAE | ΔIAU | replicas |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in table.itertuples():
        row = table.loc[r.Index]
        lines.append(
            f"| {r.case} | {CONTROLLERS[r.controller]} | {r.approximator} | {r.diverged}/{r.runs} "
            f"[{r.diverged_low:.2f}, {r.diverged_high:.2f}] | "
            + " | ".join(_with_interval(row, m) for m in METRICS + ("dIAE", "dIAU")) + f" | {_replica_mark(row)} |")
    lines += ["", "## What it shows", ""] + findings(table)
    if figure:
        lines += ["", f"![IAE against IAU per case]({figure})"]
    return "\n".join(lines) + "\n"


def plot(table: pd.DataFrame, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import LogLocator, NullFormatter, ScalarFormatter

    cases = sorted(table.case.unique())
    fig, axes = plt.subplots(1, len(cases), figsize=(5 * len(cases), 4.6), squeeze=False)
    style = {name: (f"C{k}", marker) for k, (name, marker) in enumerate(zip(CONTROLLERS, "osDv^PX"))}
    for ax, case in zip(axes[0], cases):
        for r in table[table.case == case].itertuples():
            if not np.isfinite(r.IAE):
                continue
            colour, marker = style[r.controller]
            ax.errorbar(r.IAE, r.IAU, xerr=[[r.IAE - r.IAE_low], [r.IAE_high - r.IAE]],
                        yerr=[[r.IAU - r.IAU_low], [r.IAU_high - r.IAU]], marker=marker, color=colour,
                        linestyle="none", capsize=3, fillstyle="none" if r.approximator == "type1" else "full",
                        label=f"{CONTROLLERS[r.controller]} ({r.approximator})")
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
    fig.savefig(path, dpi=120, metadata={"Software": None})
    plt.close(fig)


def write(root: Path, out: Path, figures: bool = True, replicas: Path | None = None) -> pd.DataFrame:
    table = summarise(load(root))
    if replicas is not None:
        table = table.merge(replica_classes(load(replicas)), on=["case", "controller", "approximator"], how="left")
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / "summary.csv", table.to_csv(index=False, float_format="%.6g"))
    figure = None
    if figures:
        plot(table, out / "comparators.png")
        figure = "comparators.png"
    atomic_write_text(out / "README.md", markdown(table, figure))
    return table


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0])
    p.add_argument("root", metavar="DIR", help="the Monte Carlo directory of `make comparators`")
    p.add_argument("--out", default="reports/comparators", help="output directory (default reports/comparators)")
    p.add_argument("--replicas", metavar="DIR", help="the same cells as replicas (perturbation=replicas)")
    p.add_argument("--no-figures", action="store_true")
    args = p.parse_args(sys.argv[1:] if argv is None else argv)
    try:
        table = write(Path(args.root), Path(args.out), figures=not args.no_figures,
                      replicas=Path(args.replicas) if args.replicas else None)
    except ComparatorError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    print(f"{PROG}: {len(table)} cells -> {args.out}")
    return 0
