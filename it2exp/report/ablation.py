"""Ablation pages: IAE/IAU against one setting, per cell, the paper's setting marked.

    it2exp-report ablation NAME [--dir experiments/ablations/NAME] [--out reports/ablations]
    it2exp-report ablation --all [--root experiments/ablations] [--out reports/ablations]

Each ablation is one Hydra multirun defined by `conf/experiment/ablation_<NAME>.yaml`
(its `hydra.sweeper.params` list the settings and cells; `make ablation-<NAME>` runs it
and then this page). The page reads every `traces.h5` below the sweep directory, takes the
setting and the cell (approximator, controller) from the config stored in each file, not
from directory names, and writes `<out>/<NAME>.md` and `<out>/<NAME>.png`. `--all` writes
the page of every ablation whose sweep directory exists, and `<out>/README.md`, an index.

Files of one sweep must differ only in the swept key and the cell; anything else (e.g. a
leftover job with another horizon) is refused with the differing keys named. Values are
the mean over a job's ok runs (the ablations run 1 seed: the paper's deterministic
scenario). The report never simulates.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Dict, List, Optional, Sequence, Tuple

import numpy as np

import pandas as pd
import yaml

from ..compose import conf_dir
from . import ReportError, cfg_get
from .calibration import spread_of
from .cells import CELLS as CELL_ORDER, CELL_LABEL as LABEL, TYPE1, TYPE2, case_number, cell_name
from .frame import actual_case, config_of, config_value, find_traces, is_case, runs, switches
from .output import Output
from .sweep import command, overrides_of, random_text
from .render import md_table, png as _png, render, shown as _shown, sig as g

DEFAULT_ROOT = "experiments/ablations"
DEFAULT_OUT = "reports/ablations"
METRICS = ("IAE_1", "IAE_2", "IAU_1", "IAU_2")
STYLE = {TYPE1: dict(color="tab:blue", linestyle="-.", marker="s"),
         TYPE2: dict(color="tab:red", linestyle="-", marker="o"),
         ("type1", "iait2f"): dict(color="tab:green", linestyle=":", marker="^"),
         ("it2", "baseline"): dict(color="tab:purple", linestyle="--", marker="v")}


def _identity(v):
    return v


def _n_rules(v):
    return len(v)


@dataclass(frozen=True)
class Ablation:
    """One ablation: its sweep (from its `conf/experiment/ablation_<name>.yaml`) and its page's words."""
    name: str
    case: str  # the experiment the sweep file builds on (its first default)
    swept: str  # the override the sweep varies besides the cell (a key or a config group)
    key: str  # dotted key of the stored config that holds the setting
    title: str
    label: str  # axis label of the setting
    paper: object = None  # the paper's setting in the axis' terms (None: the paper does not state it)
    default: object = None  # our default reading (the value `it2exp-run experiment=<case>` uses)
    transform: Callable = _identity  # stored config value -> setting
    categorical: bool = False
    log_x: bool = False
    note: str = ""
    varies: Tuple[str, ...] = ()  # prefixes of keys that change with the setting besides `key`


PAGES = {  # what each page says of its setting; the sweeps themselves are conf/experiment/ablation_*.yaml
    "reducer": dict(title="Type reducer", label="type reducer", paper=None, default="km", categorical=True,
                  note="Only the IT2 approximator has a type reducer. KM and EIASC are exact (they compute the same "
                  "centroid), so their rows should agree to rounding; Nie-Tan is a closed-form approximation."),
    "delta": dict(title="Footprint width δ", label="uncertain-mean half-width δ", paper=0.5, default=0.5,
                  note="δ = 0 is the type-1 limit of the IT2 approximator (the same firing as type1, exactly). "
                  "The paper's ±0.5 displacement of the centres is δ = 0.5."),
    "rules": dict(title="Number of rules", key="approximator.centres", label="number of rules M", paper=7, default=7, transform=_n_rules, varies=("plant.theta0.",),
                  note="Centres linspace(−3, 3, M) on the diagonal layout. θ₀ needs M columns: θ_f = 1 and θ_g = the "
                  "paper's 7-entry vectors linearly interpolated from the centres −3…3 onto the M centres "
                  "(conf/experiment/ablation_rules_m/m<M>.yaml), so M = 7 is exactly the paper's θ and the "
                  "default run."),
    "spread": dict(title="Centre spread", label="outermost centre s (7 centres on [−s, s])", paper=None, default=3.0, transform=spread_of,
                  note="The paper gives 7 rules but no centres (errata 8a); our default is −3…3."),
    "sigma": dict(title="σ convention", label="σ = 2 read as", paper="variance", default="std", categorical=True,
                  note="The paper writes \"variance σ = 2\" (errata 8b); our default reads σ = 2 as the standard "
                  "deviation, `variance` uses a standard deviation of √2."),
    "dt": dict(title="Integration step dt", label="dt [s]", paper=0.01, default=0.01, log_x=True,
                  note="RK4 with the control law evaluated at every stage; the paper's step is 0.01 s."),
    "delay": dict(title="Delay amplitude", label="delay amplitude a in τ(t) = a sin t [s]", paper=0.04, default=0.04,
                  note="Case 2 (delay on f₂, no hysteresis), so the delay's effect is alone; "
                                "`delay.negative=abs` (errata 6)."),
    "alpha": dict(title="Hysteresis α", label="α of (4)", paper=0.3, default=0.3, log_x=True,
                  note="Case 3 with c = B₁ = 1 as printed."),
    "c": dict(title="Hysteresis c", label="c of (4)", paper=1.0, default=1.0,
                  note="Case 3, α = 0.3, B₁ = 1: c > B₁ gives a real backlash (errata 7); c also scales the "
                  "actuator's gain (ω ≈ c·v on long monotone strokes)."),
    "b1": dict(title="Hysteresis B₁", label="B₁ of (4)", paper=1.0, default=1.0,
                  note="Case 3, α = 0.3, c = 1: B₁ < c gives a real backlash."),
}


def _ablation(path: Path) -> Ablation:
    """The ablation a sweep file declares: the case it builds on, the override it sweeps (the
    one that is not the cell) and, from PAGES, what its page calls them."""
    name = path.stem.removeprefix("ablation_")
    cfg = yaml.safe_load(path.read_text(encoding="utf-8"))
    params = cfg["hydra"]["sweeper"]["params"]
    swept = next(k for k in params if k not in ("approximator", "controller"))
    words = {"key": swept, "title": name, "label": swept, **PAGES.get(name, {})}
    return Ablation(name=name, case=cfg["defaults"][0], swept=swept, **words)


def _ablations() -> Dict[str, Ablation]:
    """Every conf/experiment/ablation_*.yaml, in the order of PAGES, then by name."""
    found = {p.stem.removeprefix("ablation_"): p for p in (conf_dir() / "experiment").glob("ablation_*.yaml")}
    order = [n for n in PAGES if n in found] + sorted(set(found) - set(PAGES))
    return {n: _ablation(found[n]) for n in order}


ABLATIONS: Dict[str, Ablation] = _ablations()


# --------------------------------------------------------------------------- loading
def load(spec: Ablation, sweep_dir) -> Tuple[pd.DataFrame, dict]:
    """The points of one ablation sweep -- one row per (setting, cell): its ok runs' mean of
    each metric, its ok and all runs, its file -- and its runs frame (for the page's setup)."""
    if not find_traces([sweep_dir]):
        raise ReportError(f"no traces.h5 found under {sweep_dir}; run `make ablation-{spec.name}` first")
    frame = runs([sweep_dir])
    _refuse_other_case(spec, frame)
    _refuse_strays(spec, frame)
    raw = config_value(frame, spec.key)
    if raw.isna().any():
        raise ReportError(f"{frame['path'][raw.isna()].iloc[0]}: its config has no {spec.key}")
    frame = frame.assign(setting=raw.map(spec.transform), cell=list(zip(frame["approximator"], frame["controller"])),
                         ok=frame["status"] == "ok")
    one = frame.groupby(["setting", "cell"])["path"].nunique()
    if (one > 1).any():
        setting, cell = one[one > 1].index[0]
        files = sorted(frame.loc[(frame["setting"] == setting) & (frame["cell"] == cell), "path"].unique())
        raise ReportError(f"{files[0]} and {files[1]} are the same setting {setting!r} and cell {cell_name(*cell)}")
    means = frame[frame["ok"]].groupby(["setting", "cell"])[list(METRICS)].mean()
    points = frame.groupby(["setting", "cell"]).agg(n_ok=("ok", "sum"), n_runs=("seed", "size"), path=("path", "first"))
    points = points.join(means).reindex(columns=["n_ok", "n_runs", "path", *METRICS]).reset_index()
    return points, frame


def _refuse_other_case(spec: Ablation, frame: pd.DataFrame) -> None:
    """The page names its scenario after the case the ablation builds on (spec.case): a sweep
    of another case (`-m experiment=case1 approximator.delta=...`) would be described as that
    case; the case is taken from each file's config (its delay and hysteresis), not a name."""
    number = case_number(spec.case)
    if number is None:
        return
    for path, meta in frame.attrs["files"].items():
        if not is_case(meta["config"], number):
            raise ReportError(f"{path}: its config ({switches(meta['config'])}) is {actual_case(meta['config'])}, "
                              f"but ablation {spec.name} builds on {spec.case}; run `make ablation-{spec.name}`, "
                              "or write a page of this sweep with `it2exp-report sweep`")


def _refuse_strays(spec: Ablation, frame: pd.DataFrame) -> None:
    """Files of one sweep may differ in the swept key (and what changes with it) and, between
    cells, in the cell's own keys; anything else is a stray job (e.g. another horizon)."""
    free = (spec.key,) + spec.varies
    settings = [k for k in frame.attrs["settings"] if not k.startswith(free)]
    per_cell = [k for k in settings if k.startswith(("approximator.", "controller."))]
    odd = [k for k in settings if k not in per_cell]
    if per_cell:
        mixed = frame.groupby(["approximator", "controller"])[per_cell].nunique(dropna=False).max() > 1
        odd += [k for k in per_cell if mixed[k]]
    if odd:
        values = config_value(frame, odd[0]).map(json.dumps)
        files = frame.groupby(values)["path"].first().sort_values()
        raise ReportError(f"{files.iloc[0]} and {files.iloc[1]} differ in {', '.join(sorted(odd)[:6])}, not only "
                          f"in {spec.key} and the cell; remove the stray job or pass its own --dir")


def _settings(spec: Ablation, points: pd.DataFrame) -> list:
    values = set(points["setting"])
    if spec.categorical:
        order = list(dict.fromkeys([spec.default, spec.paper]))
        return sorted(values, key=lambda v: (v not in order, order.index(v) if v in order else 0, str(v)))
    return sorted(values, key=float)


def _cells(points: pd.DataFrame) -> List[Tuple[str, str]]:
    present = set(points["cell"])
    return [c for c in CELL_ORDER if c in present] + sorted(present - set(CELL_ORDER))


# --------------------------------------------------------------------------- text and figure
def _mark(spec: Ablation, s) -> str:
    marks = []
    if spec.paper is not None and s == spec.paper:
        marks.append("paper")
    if s == spec.default:
        marks.append("default")
    return f" ({', '.join(marks)})" if marks else ""


def sensitivity(points: pd.DataFrame, cell, metric) -> Optional[float]:
    """max/min of a cell's metric over the settings where it is finite (None: < 2 settings)."""
    v = np.array([getattr(p, metric) for p in points.itertuples() if p.cell == cell], dtype=float)
    v = v[np.isfinite(v) & (v > 0)]
    return float(v.max() / v.min()) if v.size >= 2 else None


def figure(spec: Ablation, points: pd.DataFrame):
    from matplotlib.figure import Figure
    from matplotlib.ticker import FuncFormatter, LogLocator, NullLocator

    settings = _settings(spec, points)
    xs = {s: (i if spec.categorical else float(s)) for i, s in enumerate(settings)}
    fig = Figure(figsize=(14, 3.8), layout="constrained")
    axes = fig.subplots(1, len(METRICS))
    for ax, metric in zip(axes, METRICS):
        for cell in _cells(points):
            pts = sorted((p for p in points.itertuples() if p.cell == cell), key=lambda p: xs[p.setting])
            x = [xs[p.setting] for p in pts]
            y = [getattr(p, metric) for p in pts]
            ax.plot(x, y, label=LABEL.get(cell, cell_name(*cell)), markersize=5, linewidth=1.3,
                    **STYLE.get(cell, {}))
            bad = [xs[p.setting] for p in pts if p.n_ok < p.n_runs]
            if bad:
                ax.plot(bad, [ax.get_ylim()[1]] * len(bad), "x", color=STYLE.get(cell, {}).get("color", "k"))
        finite = [getattr(p, metric) for p in points.itertuples() if np.isfinite(getattr(p, metric))]
        if finite and min(finite) > 0 and max(finite) / min(finite) > 20:
            ax.set_yscale("log")
            ax.yaxis.set_minor_locator(LogLocator(subs=(2.0, 5.0)))
            fmt = FuncFormatter(lambda v, _: f"{v:g}")
            ax.yaxis.set_major_formatter(fmt)
            ax.yaxis.set_minor_formatter(fmt)
            ax.tick_params(axis="y", which="minor", labelsize=6)
        for value, style, text in ((spec.paper, dict(color="k", linestyle="--"), "paper"),
                                   (spec.default, dict(color="0.5", linestyle=":"), "default")):
            if value is None or value not in xs or (text == "default" and value == spec.paper):
                continue
            ax.axvline(xs[value], linewidth=1.0, **style)
            ax.annotate(text if value != spec.default or text == "default" else "paper = default",
                        (xs[value], 1.0), xycoords=("data", "axes fraction"), textcoords="offset points",
                        xytext=(2, -10), fontsize=7)
        if spec.categorical:
            ax.set_xticks(range(len(settings)), [str(s) for s in settings])
        elif spec.log_x:
            ax.set_xscale("log")
            ax.set_xticks([float(s) for s in settings], [f"{float(s):g}" for s in settings])
            ax.xaxis.set_minor_locator(NullLocator())
        ax.set_xlabel(spec.label, fontsize=8)
        ax.set_title(metric)
        ax.grid(True, alpha=0.3)
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncol=len(labels), fontsize=8, frameon=False)
    fig.suptitle(f"Ablation: {spec.title} ({spec.case}; paper's setting dashed, our default dotted)", fontsize=10)
    return fig


def _provenance(spec: Ablation, frame: pd.DataFrame, sweep_dir) -> str:
    """Where the sweep came from, as its jobs' overrides show it (sweep.command)."""
    files = sorted(frame["path"].unique())
    head = f"Generated by `it2exp-report ablation {spec.name}` from `{_shown(Path(sweep_dir))}`"
    if all(f"experiment=ablation_{spec.name}" in overrides_of(f) for f in files):
        return (f"{head}, the sweep of `conf/experiment/ablation_{spec.name}.yaml`; regenerate sweep and page with "
                f"`make ablation-{spec.name}` (a rerun resumes finished jobs). Do not edit.")
    cmd = command(files, sweep_dir)["command"]
    return (f"{head}, a sweep the jobs' overrides give as `it2exp-run -m {cmd}`. Do not edit." if cmd else
            f"{head}; no job holds `.hydra/overrides.yaml`, so the command that made the runs is not known. Do not edit.")


def _point(points: pd.DataFrame, cell, setting):
    return next((q for q in points.itertuples() if q.cell == cell and q.setting == setting), None)


def page(spec: Ablation, points: pd.DataFrame, frame: pd.DataFrame, sweep_dir) -> str:
    """<name>.md: templates/ablation.md.j2 filled from the sweep's points."""
    settings, cells = _settings(spec, points), _cells(points)
    values = [[f"{s}{_mark(spec, s)}", cell_name(*c), f"{p.n_ok}/{p.n_runs}" + (" diverged" if p.n_ok < p.n_runs else "")]
              + [g(getattr(p, m)) for m in METRICS]
              for c in cells for s in settings for p in [_point(points, c, s)] if p is not None]
    pair = ""
    if TYPE1 in cells and TYPE2 in cells:
        rows = [[f"{s}{_mark(spec, s)}"] + [g(getattr(b, m) / getattr(a, m) if getattr(a, m) else math.nan, 3)
                                            for m in METRICS]
                for s in settings for a, b in [(_point(points, TYPE1, s), _point(points, TYPE2, s))] if a and b]
        pair = md_table(["setting"] + list(METRICS), rows, ["l"] + ["r"] * 4)
    return render(
        "ablation.md.j2", spec=spec, provenance=_provenance(spec, frame, sweep_dir), settings=[str(s) for s in settings],
        cfg=config_of(frame), get=cfg_get, seeds=sorted(set(points["n_runs"])), random=random_text(frame),
        cells=[f"`{cell_name(*c)}`" for c in cells],
        values=md_table(["setting", "cell", "ok runs"] + list(METRICS), values, ["l", "l", "r"] + ["r"] * 4),
        sensitivity=md_table(["cell"] + list(METRICS), [[cell_name(*c)] + [g(sensitivity(points, c, m), 3)
                                                                            for m in METRICS] for c in cells],
                             ["l"] + ["r"] * 4),
        pair=pair, sources=[_shown(p.path) for p in sorted(points.itertuples(), key=lambda p: str(p.path))])


def write_page(name: str, sweep_dir=None, out_dir=DEFAULT_OUT, figures: bool = True) -> dict:
    """`<out_dir>/<name>.md` (and .png) of one ablation's sweep."""
    with Output(dirs=[out_dir]) as output:
        r = _page_files(name, sweep_dir, Path(out_dir), figures)
        output.publish(r["files"])
    return r


def _page_files(name: str, sweep_dir, out: Path, figures: bool) -> dict:
    if name not in ABLATIONS:
        raise ReportError(f"unknown ablation {name!r}; known: {', '.join(ABLATIONS)}")
    spec = ABLATIONS[name]
    sweep_dir = Path(sweep_dir or Path(DEFAULT_ROOT) / name)
    points, frame = load(spec, sweep_dir)
    files = {out / f"{name}.png": _png(figure(spec, points))} if figures else {}
    files[out / f"{name}.md"] = page(spec, points, frame, sweep_dir)
    return {"spec": spec, "points": points, "page": out / f"{name}.md", "files": files}


def index(results: Sequence[dict], missing: Sequence[str]) -> str:
    parts = ["# Ablations", "",
             "Generated by `it2exp-report ablation --all`; `make ablations` reruns every sweep (resuming "
             "finished jobs) and every page. One page per ablation, each from its own Hydra multirun "
             "(`conf/experiment/ablation_<name>.yaml`, output in `experiments/ablations/<name>/`).", "",
             "Sensitivity = max / min of IAE_1 over the ablation's settings where the cell did not "
             "diverge (1 = no effect); diverged points are counted over all cells and settings.", ""]
    body = []
    for r in results:
        spec, points = r["spec"], r["points"]
        cells = _cells(points)

        def sens(cell):
            return g(sensitivity(points, cell, "IAE_1"), 3) if cell in cells else ""
        body.append([f"[{spec.title}]({spec.name}.md)", f"`{spec.key}`", spec.case,
                     ", ".join(str(s) for s in _settings(spec, points)),
                     "" if spec.paper is None else str(spec.paper),
                     sens(("it2", "iait2f")), sens(("type1", "baseline")),
                     ", ".join(str(p.setting) for p in sorted(points.itertuples(), key=lambda p: str(p.setting))
                               if p.cell == ("it2", "iait2f") and p.n_ok < p.n_runs) or "none",
                     f"{int((points['n_ok'] < points['n_runs']).sum())}/{len(points)}"])
    parts.append(md_table(["ablation", "key", "case", "settings", "paper", "IAE_1 sensitivity it2+iait2f",
                           "IAE_1 sensitivity type1+baseline", "it2+iait2f diverges at", "diverged points"], body,
                          ["l", "l", "l", "l", "l", "r", "r", "l", "r"]))
    if missing:
        parts += ["", "Not run yet: " + ", ".join(f"`make ablation-{m}`" for m in missing)]
    return "\n".join(parts) + "\n"


def write_all(root=DEFAULT_ROOT, out_dir=DEFAULT_OUT, figures: bool = True) -> dict:
    """The page of every ablation whose sweep exists below `root`, and the index README.md."""
    results, missing, out = [], [], Path(out_dir)
    with Output(dirs=[out]) as output:
        for name in ABLATIONS:
            if find_traces([Path(root) / name]):
                results.append(_page_files(name, Path(root) / name, out, figures))
            else:
                missing.append(name)
        files = {path: text for r in results for path, text in r["files"].items()}
        output.publish({**files, out / "README.md": index(results, missing)})
    return {"results": results, "missing": missing}


COMMAND = "ablation"
ORDER = 20
HELP = "an ablation page, or --all of them"


def arguments(p) -> None:
    p.add_argument("name", nargs="?", help=f"one of {', '.join(ABLATIONS)}")
    p.add_argument("--all", action="store_true", help="every ablation whose sweep exists, and the index")
    p.add_argument("--dir", help="the sweep directory (default experiments/ablations/NAME)")
    p.add_argument("--root", default=DEFAULT_ROOT, help="where --all looks for the sweeps")
    p.add_argument("--out", default=DEFAULT_OUT)
    p.add_argument("--no-figures", action="store_true", help="write the tables and text only")


def main(args) -> str:
    if bool(args.name) == bool(args.all):
        raise ReportError("ablation: give one ablation NAME or --all")
    if args.name:
        r = write_page(args.name, args.dir, args.out, not args.no_figures)
        return f"{args.name}: {len(r['points'])} points -> {r['page']}"
    r = write_all(args.root, args.out, not args.no_figures)
    return (f"{len(r['results'])} pages" + (f", not run: {', '.join(r['missing'])}" if r["missing"] else "")
            + f" -> {args.out}")
