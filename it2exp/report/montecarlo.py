"""Monte Carlo report: per-cell statistics and paired comparisons over seeds.

    it2exp-report montecarlo [DIR ...] [--out reports/montecarlo]
    python -m it2exp.report.montecarlo measure --log DIR/resources.json --count DIR -- CMD ...

`report` (the default) reads every `traces.h5` below DIR (default experiments/montecarlo,
what `make montecarlo` writes), groups them into cells (case, approximator, controller)
from the config stored in each file -- several files of one cell (seed batches of a
cluster sweep) are merged when they hold the same config -- and writes into --out:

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

`measure` runs a command (the sweep) and appends its wall time and peak memory to a JSON
log, which the page shows. It does not simulate anything itself. The report never
simulates either; statistics come from `it2exp.stats` (deterministic: fixed RNG seed).
"""
from __future__ import annotations

import argparse
import io
import json
import math
import os
import re
import subprocess
import sys
import time
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

from .. import stats
from . import ReportError, atomic_write_bytes, atomic_write_text, cfg_get, find_traces
from .markdown import csv_text, md_table

PROG = "it2exp-report montecarlo"
DEFAULT_INPUT = "experiments/montecarlo"
DEFAULT_OUT = "reports/montecarlo"
RESOURCES = "resources.json"
CELLS = (("type1", "baseline"), ("type1", "iait2f"), ("it2", "baseline"), ("it2", "iait2f"))
CELL_LABEL = {("type1", "baseline"): "type1+baseline (type-1 [24])", ("type1", "iait2f"): "type1+iait2f",
              ("it2", "baseline"): "it2+baseline", ("it2", "iait2f"): "it2+iait2f (IT2 IAIT2F)"}
# (id, title, a, b): the difference is b - a; b "wins" a seed when its metric is lower.
COMPARISONS = (
    ("paper_pair", "type-1 [24] -> IT2 IAIT2F (the paper's comparison)", ("type1", "baseline"), ("it2", "iait2f")),
    ("approximator@iait2f", "approximator type1 -> it2, controller iait2f", ("type1", "iait2f"), ("it2", "iait2f")),
    ("approximator@baseline", "approximator type1 -> it2, controller baseline", ("type1", "baseline"), ("it2", "baseline")),
    ("controller@it2", "controller baseline -> iait2f, approximator it2", ("it2", "baseline"), ("it2", "iait2f")),
    ("controller@type1", "controller baseline -> iait2f, approximator type1", ("type1", "baseline"), ("type1", "iait2f")),
)
_CASE_RE = re.compile(r"case[\s_-]*(\d+)", re.IGNORECASE)
PNG_DPI = 120


# --------------------------------------------------------------------------- loading
@dataclass
class MCCell:
    """The runs of one (case, approximator, controller) cell, from one or more trace files."""

    case_name: str
    approximator: str
    controller: str
    config: dict
    config_hash: str
    files: List[Path] = field(default_factory=list)
    seeds: np.ndarray = field(default_factory=lambda: np.empty(0, dtype=int))
    status: np.ndarray = field(default_factory=lambda: np.empty(0, dtype=object))
    metrics: Dict[str, np.ndarray] = field(default_factory=dict)  # name -> (n_runs,), NaN if diverged

    @property
    def key(self) -> Tuple[str, str, str]:
        return (self.case_name, self.approximator, self.controller)

    @property
    def case(self) -> Optional[int]:
        m = _CASE_RE.search(self.case_name)
        return int(m.group(1)) if m else None

    @property
    def n_diverged(self) -> int:
        return int(np.sum(self.status != "ok"))

    def values(self, metric: str, seeds: Sequence[int]) -> np.ndarray:
        """The metric at the given seeds (NaN where the seed is missing or diverged)."""
        lookup = dict(zip(self.seeds.tolist(), self.metrics[metric].tolist()))
        return np.array([lookup.get(int(s), math.nan) for s in seeds], dtype=float)


def _read(path: Path) -> Tuple[dict, str, List[dict]]:
    import yaml

    from .. import traces

    meta, runs = traces.read_traces(path, datasets=False)
    if "config" not in meta:
        raise ReportError(f"{path}: no root attribute 'config'")
    return yaml.safe_load(str(meta["config"])) or {}, str(meta.get("config_hash", "")), list(runs.values())


def _metric_columns(runs: List[dict]) -> Dict[str, int]:
    """IAE_1.., IAU_1..: the per-output integral metrics, from the first run's attributes."""
    for run in runs:
        out = {}
        for name in ("IAE", "IAU"):
            v = np.atleast_1d(np.asarray(run["metrics"].get(name, []), dtype=float))
            for i in range(v.size):
                out[f"{name}_{i + 1}"] = i
        if out:
            return out
    return {}


def load(paths: Sequence) -> Dict[Tuple[str, str, str], MCCell]:
    """Every cell below `paths`; files of one cell are merged (same config hash required)."""
    files = find_traces(paths)
    if not files:
        raise ReportError(f"no traces.h5 found under {', '.join(map(str, paths)) or '(no path given)'}")
    cells: Dict[Tuple[str, str, str], MCCell] = {}
    for f in files:
        try:
            config, digest, runs = _read(f)
        except (OSError, KeyError, ValueError) as exc:
            raise ReportError(f"{f}: cannot read ({type(exc).__name__}: {exc})") from None
        key = (str(cfg_get(config, "name", "default")), str(cfg_get(config, "approximator.kind", "?")),
               str(cfg_get(config, "controller.kind", "?")))
        cell = cells.get(key)
        if cell is None:
            cell = cells[key] = MCCell(*key, config=config, config_hash=digest)
        elif cell.config_hash != digest:
            raise ReportError(f"{f} and {cell.files[0]} are both cell {'/'.join(key)} but hold different "
                              "configs; pass directories of one study")
        cols = _metric_columns(runs)
        seeds = np.array([int(r["seed"]) for r in runs], dtype=int)
        clash = set(seeds.tolist()) & set(cell.seeds.tolist())
        if clash:
            raise ReportError(f"{f}: seeds {sorted(clash)[:5]} of cell {'/'.join(key)} are also in {cell.files[0]}")
        status = np.array([str(r["status"]) for r in runs], dtype=object)
        cell.files.append(f)
        cell.seeds = np.concatenate([cell.seeds, seeds])
        cell.status = np.concatenate([cell.status, status])
        for name, i in cols.items():
            base = name.split("_")[0]
            vals = np.array([float(np.atleast_1d(r["metrics"][base])[i]) if r["status"] == "ok" else math.nan
                             for r in runs])
            cell.metrics[name] = np.concatenate([cell.metrics.get(name, np.empty(0)), vals])
    for cell in cells.values():
        order = np.argsort(cell.seeds, kind="stable")
        cell.seeds, cell.status = cell.seeds[order], cell.status[order]
        cell.metrics = {k: v[order] for k, v in cell.metrics.items()}
    return cells


def _cases(cells) -> List[str]:
    names = {c.case_name: c.case for c in cells.values()}
    return sorted(names, key=lambda n: (names[n] is None, names[n] or 0, n))


def _metrics(cells) -> List[str]:
    names = set()
    for c in cells.values():
        names |= set(c.metrics)
    return sorted(names, key=lambda n: (n.split("_")[0] != "IAE", int(n.split("_")[1])))


# --------------------------------------------------------------------------- statistics
def summary_rows(cells, level=stats.DEFAULT_LEVEL, B=stats.DEFAULT_B, seed=stats.DEFAULT_SEED) -> List[dict]:
    rows = []
    for case in _cases(cells):
        for ak in CELLS:
            cell = cells.get((case, *ak))
            if cell is None:
                continue
            for metric in _metrics(cells):
                d = stats.describe(cell.metrics.get(metric, np.empty(0)), level, B, seed)
                rows.append({"case": case, "approximator": ak[0], "controller": ak[1], "metric": metric,
                             "runs": int(cell.seeds.size), "diverged": cell.n_diverged, **d})
    return rows


def paired_rows(cells, level=stats.DEFAULT_LEVEL, B=stats.DEFAULT_B, seed=stats.DEFAULT_SEED) -> List[dict]:
    rows = []
    for case in _cases(cells):
        for cid, title, a_key, b_key in COMPARISONS:
            a, b = cells.get((case, *a_key)), cells.get((case, *b_key))
            if a is None or b is None:
                continue
            common = sorted(set(a.seeds.tolist()) & set(b.seeds.tolist()))
            for metric in _metrics(cells):
                if metric not in a.metrics or metric not in b.metrics:
                    continue
                p = stats.paired(a.values(metric, common), b.values(metric, common), level, B, seed)
                rows.append({"case": case, "comparison": cid, "title": title, "a": "+".join(a_key),
                             "b": "+".join(b_key), "metric": metric, "seeds_common": len(common), **p})
    return rows


# --------------------------------------------------------------------------- text
def g(x, digits: int = 4) -> str:
    """Fixed significant digits ('' for NaN/None)."""
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return ""
    x = float(x)
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return f"{x:.{digits}g}"


def pct(x) -> str:
    return "" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{100 * x:.1f} %"


def _ci(lo, hi, digits=4) -> str:
    return f"[{g(lo, digits)}, {g(hi, digits)}]"


SUMMARY_FIELDS = ("case", "approximator", "controller", "metric", "runs", "diverged", "n", "n_missing",
                  "mean", "std", "median", "ci_low", "ci_high")
PAIRED_FIELDS = ("case", "comparison", "a", "b", "metric", "seeds_common", "n", "n_dropped", "mean_a", "mean_b",
                 "diff", "diff_low", "diff_high", "ratio", "ratio_low", "ratio_high", "n_wins", "wins",
                 "wins_low", "wins_high", "n_all", "n_a_failed", "n_b_failed", "n_wins_all", "wins_all",
                 "wins_all_low", "wins_all_high")


def _csv(rows: List[dict], fields: Sequence[str]) -> str:
    def cell(v):
        if isinstance(v, float):
            return "" if math.isnan(v) else repr(round(v, 10))
        return v
    return csv_text(fields, [[cell(r.get(k)) for k in fields] for r in rows])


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


def _setup_lines(cells) -> List[str]:
    any_cell = next(iter(cells.values()))
    c = any_cell.config
    seeds = sorted(set().union(*[set(x.seeds.tolist()) for x in cells.values()]))
    per_cell = sorted({x.seeds.size for x in cells.values()})
    d = cfg_get(c, "disturbance", {}) or {}
    lines = [
        f"- Cells: {len(cells)} ({', '.join(_cases(cells))} × approximator × controller); "
        f"seeds per cell: {', '.join(map(str, per_cell))} (seeds {seeds[0]}…{seeds[-1]}, the same seeds in every cell).",
        f"- Simulation: horizon {cfg_get(c, 'sim.horizon')} s, dt = {cfg_get(c, 'sim.dt')} s, method "
        f"`{cfg_get(c, 'sim.method')}`, engine `{cfg_get(c, 'sim.engine', 'compiled')}`.",
        "- Randomness, drawn per seed from the run's own streams (identical across cells for one seed):",
        f"  - disturbance d(t): `{d.get('kind')}`, RMS amplitude {d.get('amplitude')}"
        + (f", bandwidth {d.get('bandwidth')} rad/s" if d.get("kind") == "bandlimited" else
           f", {d.get('n_components')} sinusoids" if d.get("kind") == "sinusoids" else ""),
        f"  - measurement noise on y: σ = {d.get('noise_std')} (`disturbance.noise_std`)",
        f"  - plant parameters: uniform ± relative {cfg_get(c, 'plant.uncertainty', {})} (`plant.uncertainty`)",
        f"  - initial state: x(0) = plant.x0 + N(0, {cfg_get(c, 'plant.x0_noise_std')}²) (`plant.x0_noise_std`)",
        f"- Metrics: IAE_i = ∫|y_i − y_mi| dt and IAU_i = ∫|u_i| dt over the horizon (the integral reading, "
        f"`errata.metric={cfg_get(c, 'errata.metric', 'integral')}` in the configs; the time mean is the integral / "
        f"{cfg_get(c, 'sim.horizon')}).",
        f"- Statistics (`it2exp.stats`): mean, std (ddof = 1) and the 95 % percentile bootstrap CI of the mean "
        f"(B = {stats.DEFAULT_B} resamples of the seeds, RNG seed {stats.DEFAULT_SEED}, so the page is "
        "deterministic). Paired comparisons resample seeds jointly for both cells; \"b wins\" is the share of "
        "seeds where b's metric is lower, with its Wilson 95 % interval. Diverged runs are counted, left out "
        "of the means, and a seed where either side diverged is dropped from its pair's means and "
        "differences (\"pairs\", \"b wins\"); \"b wins, diverged = loss\" scores every seed where at least "
        "one side finished, a diverged run losing.",
    ]
    return lines


def _range(rows, comparison, case) -> str:
    r = [x["ratio"] for x in rows if x["comparison"] == comparison and x["case"] == case and np.isfinite(x["ratio"])]
    return f"{g(min(r), 3)}–{g(max(r), 3)}" if r else "—"


def headline_lines(cells, paired: List[dict]) -> List[str]:
    """One sentence per case: the paper pair, then what each factor alone contributes."""
    lines = []
    for case in _cases(cells):
        rows = [r for r in paired if r["case"] == case and r["comparison"] == "paper_pair"]
        if not rows:
            continue
        ratios = ", ".join(f"{g(r['ratio'], 3)} ({r['metric']})" for r in rows)
        wins = min(r["wins_all"] for r in rows)
        a_fail, b_fail, n = rows[0]["n_a_failed"], rows[0]["n_b_failed"], rows[0]["seeds_common"]
        lines.append(
            f"- **{case}**: mean it2+iait2f / type1+baseline = {ratios}; IT2 is better on ≥ {pct(wins)} of "
            f"the seeds in each metric (a diverged run losing); diverged: type1+baseline "
            f"{a_fail}/{n}, it2+iait2f {b_fail}/{n}. The approximator alone (type1 → it2 under iait2f) "
            f"changes the means by ×{_range(paired, 'approximator@iait2f', case)}; the controller alone "
            f"(baseline → iait2f with type1) by ×{_range(paired, 'controller@type1', case)}.")
    return lines


def _resources_lines(log_path: Path) -> List[str]:
    if not log_path.is_file():
        return [f"- Not measured (no `{log_path.name}` in the input directory; `make montecarlo` writes it)."]
    try:
        records = json.loads(log_path.read_text())
    except (OSError, ValueError):
        return [f"- `{log_path}` is unreadable."]
    simulating = [r for r in records if r.get("runs_after", 0) > r.get("runs_before", 0)]
    lines = []
    for r in (simulating[-1:] or records[-1:]):
        lines.append(
            f"- Sweep ({r.get('started', '?')}): wall time **{r['wall_s']:.0f} s** ({r['wall_s'] / 60:.1f} min) "
            f"for {r.get('runs_after', 0) - r.get('runs_before', 0)} runs simulated "
            f"({r.get('runs_after', '?')} complete afterwards); peak memory **{r['peak_rss_tree_mib']:.0f} MiB** "
            f"(sum of the RSS of the process tree, sampled every {r.get('interval_s', 0.25)} s; the largest "
            f"single process: {r['max_rss_single_mib']:.0f} MiB); {r.get('cpus', '?')} CPUs, "
            f"exit status {r.get('returncode')}.")
        lines.append(f"  Command: `{r.get('command', '')}`")
    if len(records) > len(simulating[-1:] or records[-1:]):
        lines.append(f"- {len(records)} invocations logged in `{log_path.name}` (later ones may be resumes).")
    return lines


def page(cells, summary: List[dict], paired: List[dict], sources: Sequence, resources: Path,
         figures: Sequence[str]) -> str:
    metrics = _metrics(cells)
    parts = [
        "# Monte Carlo: cases 1–3 × approximator × controller",
        "",
        "Generated by `it2exp-report montecarlo`; do not edit (regenerate with `make montecarlo`, which "
        "resumes complete runs, or `it2exp-report montecarlo experiments/montecarlo` for the page alone).",
        "",
        "## Setup",
        "",
        *_setup_lines(cells),
        "",
        "## Resources",
        "",
        *_resources_lines(resources),
        "",
        "## In short",
        "",
        *headline_lines(cells, paired),
        "",
    ]
    for cid, title, a_key, b_key in COMPARISONS:
        rows = [r for r in paired if r["comparison"] == cid]
        if not rows:
            continue
        head = "## Headline: " if cid == "paper_pair" else "### "
        if cid == "approximator@iait2f":
            parts += ["## Per factor (same seeds)", ""]
        parts += [f"{head}{title}", "", f"a = `{'+'.join(a_key)}`, b = `{'+'.join(b_key)}`; "
                  "b − a < 0 and b / a < 1 mean b is better.", "", _paired_table(rows)]
    parts += ["## Per cell", "", _summary_table(summary, metrics)]
    if figures:
        parts += ["## Figures", ""]
        for fig in figures:
            parts += [f"![{fig}]({fig})", ""]
        parts += ["`boxes.png`: each cell's distribution over seeds (log scale; box = quartiles, whiskers = "
                  "1.5 IQR). `paired.png`: per-seed ratios b / a of each comparison (log scale; below 1: b "
                  "better).", ""]
    parts += ["## Sources", ""] + [f"- `{s}`" for s in sources] + [""]
    return "\n".join(parts)


# --------------------------------------------------------------------------- figures
def _png(fig) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=PNG_DPI, metadata={"Software": None})
    return buf.getvalue()


def _plain_log_ticks(ax) -> None:
    from matplotlib.ticker import FuncFormatter, LogLocator

    ax.yaxis.set_minor_locator(LogLocator(subs=(2.0, 5.0)))
    fmt = FuncFormatter(lambda v, _: f"{v:g}")
    ax.yaxis.set_major_formatter(fmt)
    ax.yaxis.set_minor_formatter(fmt)
    ax.tick_params(axis="y", which="both", labelsize=7)


def boxes_figure(cells):
    from matplotlib.figure import Figure

    cases, metrics = _cases(cells), _metrics(cells)
    fig = Figure(figsize=(3.6 * len(cases), 2.4 * len(metrics)), layout="constrained")
    axes = fig.subplots(len(metrics), len(cases), squeeze=False)
    colors = {("type1", "baseline"): "tab:blue", ("it2", "iait2f"): "tab:red"}
    for j, case in enumerate(cases):
        for i, metric in enumerate(metrics):
            ax = axes[i][j]
            data, labels, cols = [], [], []
            for ak in CELLS:
                cell = cells.get((case, *ak))
                if cell is None or metric not in cell.metrics:
                    continue
                v = cell.metrics[metric]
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
        _plain_log_ticks(ax)
    ax.tick_params(axis="x", labelsize=7)
    ax.grid(True, axis="y", alpha=0.3)
    if title is not None:
        ax.set_title(title)
    if ylabel is not None:
        ax.set_ylabel(ylabel, **({} if ylabel_size is None else {"fontsize": ylabel_size}))


def paired_figure(cells):
    from matplotlib.figure import Figure

    cases, metrics = _cases(cells), _metrics(cells)
    comps = [c for c in COMPARISONS if any(cells.get((k, *c[2])) and cells.get((k, *c[3])) for k in cases)]
    fig = Figure(figsize=(3.6 * len(cases), 2.3 * max(1, len(comps))), layout="constrained")
    axes = fig.subplots(max(1, len(comps)), len(cases), squeeze=False)
    for i, (cid, title, a_key, b_key) in enumerate(comps):
        for j, case in enumerate(cases):
            ax = axes[i][j]
            a, b = cells.get((case, *a_key)), cells.get((case, *b_key))
            if a is None or b is None:
                ax.set_axis_off()
                continue
            common = sorted(set(a.seeds.tolist()) & set(b.seeds.tolist()))
            data = []
            for m in metrics:
                r = b.values(m, common) / a.values(m, common)
                data.append(r[np.isfinite(r) & (r > 0)])
            ax.boxplot(data, tick_labels=metrics, widths=0.6, flierprops=dict(markersize=2))
            ax.axhline(1.0, color="k", linewidth=0.8, linestyle="--")
            _style_box_axis(ax, all(d.size for d in data), case if i == 0 else None,
                            f"{'+'.join(b_key)}\n/ {'+'.join(a_key)}" if j == 0 else None, ylabel_size=8)
    return fig


# --------------------------------------------------------------------------- entry points
def _shown(p: Path) -> str:
    try:
        return p.resolve().relative_to(Path.cwd().resolve()).as_posix()
    except ValueError:
        return p.as_posix()


def write_report(paths: Sequence, out_dir, figures: bool = True) -> dict:
    cells = load(paths)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    summary = summary_rows(cells)
    paired = paired_rows(cells)
    atomic_write_text(out / "summary.csv", _csv(summary, SUMMARY_FIELDS))
    atomic_write_text(out / "paired.csv", _csv(paired, PAIRED_FIELDS))
    figs = []
    if figures:
        atomic_write_bytes(out / "boxes.png", _png(boxes_figure(cells)))
        atomic_write_bytes(out / "paired.png", _png(paired_figure(cells)))
        figs = ["boxes.png", "paired.png"]
    roots = [Path(p) for p in paths]
    resources = next((r / RESOURCES for r in roots if (r / RESOURCES).is_file()), roots[0] / RESOURCES)
    sources = [f"{'/'.join(c.key)}: " + ", ".join(_shown(f) for f in c.files) + f" ({c.seeds.size} runs)"
               for c in sorted(cells.values(), key=lambda c: (c.case or 0, c.key))]
    atomic_write_text(out / "README.md", page(cells, summary, paired, sources, resources, figs))
    return {"cells": cells, "summary": summary, "paired": paired, "out": out}


def _count_runs(root: Optional[str]) -> int:
    if not root or not Path(root).exists():
        return 0
    from .. import traces

    return sum(len(traces.completed_seeds(p)) for p in find_traces([root]))


def _tree_rss(proc) -> int:
    import psutil

    total = 0
    try:
        members = [proc] + proc.children(recursive=True)
    except psutil.Error:
        return 0
    for p in members:
        try:
            total += p.memory_info().rss
        except psutil.Error:
            pass
    return total


def measure(command: Sequence[str], log_path, count: Optional[str] = None, interval: float = 0.25) -> int:
    """Run `command`; append {wall_s, peak_rss_tree_mib, max_rss_single_mib, ...} to the JSON list at `log_path`."""
    import resource

    before = _count_runs(count)
    started = datetime.now(timezone.utc).isoformat(timespec="seconds")
    t0 = time.perf_counter()
    child = subprocess.Popen(list(command))
    peak = 0
    try:
        import psutil

        watched = psutil.Process(child.pid)
    except Exception:  # psutil missing: only the rusage maximum is available
        watched = None
    while child.poll() is None:
        if watched is not None:
            peak = max(peak, _tree_rss(watched))
        time.sleep(interval)
    wall = time.perf_counter() - t0
    single = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024.0  # KiB -> MiB (Linux)
    record = {"started": started, "command": " ".join(command), "returncode": child.returncode,
              "wall_s": round(wall, 2), "peak_rss_tree_mib": round(max(peak / 2**20, single), 1),
              "max_rss_single_mib": round(single, 1), "interval_s": interval, "cpus": os.cpu_count(),
              "runs_before": before, "runs_after": _count_runs(count)}
    log_path = Path(log_path)
    try:
        records = json.loads(log_path.read_text()) if log_path.is_file() else []
    except ValueError:
        records = []
    records.append(record)
    atomic_write_text(log_path, json.dumps(records, indent=1) + "\n")
    print(f"measure: {wall:.1f} s wall, peak {record['peak_rss_tree_mib']:.0f} MiB (tree), "
          f"{record['runs_after'] - before} runs simulated -> {log_path}", file=sys.stderr)
    return child.returncode


def main(argv: Optional[List[str]] = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] == "measure":
        p = argparse.ArgumentParser(prog=f"{PROG} measure", description=measure.__doc__)
        p.add_argument("--log", required=True, help="JSON log to append to")
        p.add_argument("--count", help="directory whose complete runs are counted before and after")
        p.add_argument("--interval", type=float, default=0.25)
        p.add_argument("command", nargs=argparse.REMAINDER)
        args = p.parse_args(argv[1:])
        cmd = args.command[1:] if args.command[:1] == ["--"] else args.command
        if not cmd:
            p.error("no command given (put it after --)")
        Path(args.log).parent.mkdir(parents=True, exist_ok=True)
        return measure(cmd, args.log, args.count, args.interval)
    if argv and argv[0] == "report":
        argv = argv[1:]
    p = argparse.ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0])
    p.add_argument("paths", nargs="*", metavar="DIR", help=f"Monte Carlo directories (default {DEFAULT_INPUT})")
    p.add_argument("--out", default=DEFAULT_OUT, help=f"output directory (default {DEFAULT_OUT})")
    p.add_argument("--no-figures", action="store_true")
    args = p.parse_args(argv)
    t0 = time.perf_counter()
    try:
        result = write_report(args.paths or [DEFAULT_INPUT], args.out, figures=not args.no_figures)
    except ReportError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    print(f"{PROG}: {len(result['cells'])} cells, {len(result['paired'])} paired comparisons "
          f"({time.perf_counter() - t0:.1f} s) -> {result['out']}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
