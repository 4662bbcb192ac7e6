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

from . import ReportError, atomic_write_bytes, atomic_write_text, cfg_get
from .frame import find_traces
from ..config import flatten
from .render import md_table, png as _png, shown as _shown, sig as g

DEFAULT_ROOT = "experiments/ablations"
DEFAULT_OUT = "reports/ablations"
METRICS = ("IAE_1", "IAE_2", "IAU_1", "IAU_2")
CELL_ORDER = (("type1", "baseline"), ("type1", "iait2f"), ("it2", "baseline"), ("it2", "iait2f"))
STYLE = {("type1", "baseline"): dict(color="tab:blue", linestyle="-.", marker="s"),
         ("it2", "iait2f"): dict(color="tab:red", linestyle="-", marker="o"),
         ("type1", "iait2f"): dict(color="tab:green", linestyle=":", marker="^"),
         ("it2", "baseline"): dict(color="tab:purple", linestyle="--", marker="v")}
LABEL = {("type1", "baseline"): "type1+baseline (type-1 [24])", ("it2", "iait2f"): "it2+iait2f (IT2 IAIT2F)",
         ("type1", "iait2f"): "type1+iait2f", ("it2", "baseline"): "it2+baseline"}
IGNORED = ("name", "seeds", "n_jobs", "batch_size", "overwrite")


def _identity(v):
    return v


def _n_rules(v):
    return len(v)


def _outer_centre(v):
    return round(float(max(abs(float(c)) for c in v)), 6)


@dataclass(frozen=True)
class Ablation:
    name: str
    title: str
    key: str  # dotted key of the stored config that the sweep varies
    label: str  # axis label of the setting
    paper: object  # the paper's setting in the axis' terms (None: the paper does not state it)
    default: object  # our default reading (the value `it2exp-run experiment=<case>` uses)
    case: str = "case3"
    transform: Callable = _identity  # stored config value -> setting
    categorical: bool = False
    log_x: bool = False
    note: str = ""
    sweep_key: str = ""  # the override the sweep varies, when it is not `key` (e.g. a config group)
    varies: Tuple[str, ...] = ()  # prefixes of keys that change with the setting besides `key`

    @property
    def swept(self) -> str:
        return self.sweep_key or self.key


ABLATIONS: Dict[str, Ablation] = {a.name: a for a in (
    Ablation("reducer", "Type reducer", "approximator.reducer", "type reducer", None, "km", categorical=True,
             note="Only the IT2 approximator has a type reducer. KM and EIASC are exact (they compute the same "
                  "centroid), so their rows should agree to rounding; Nie-Tan is a closed-form approximation."),
    Ablation("delta", "Footprint width δ", "approximator.delta", "uncertain-mean half-width δ", 0.5, 0.5,
             note="δ = 0 is the type-1 limit of the IT2 approximator (the same firing as type1, exactly). "
                  "The paper's ±0.5 displacement of the centres is δ = 0.5."),
    Ablation("rules", "Number of rules", "approximator.centres", "number of rules M", 7, 7, transform=_n_rules,
             sweep_key="experiment/ablation_rules_m@_global_", varies=("plant.theta0.",),
             note="Centres linspace(−3, 3, M) on the diagonal layout. θ₀ needs M columns: θ_f = 1 and θ_g = the "
                  "paper's 7-entry vectors linearly interpolated from the centres −3…3 onto the M centres "
                  "(conf/experiment/ablation_rules_m/m<M>.yaml), so M = 7 is exactly the paper's θ and the "
                  "default run."),
    Ablation("spread", "Centre spread", "approximator.centres", "outermost centre s (7 centres on [−s, s])",
             None, 3.0, transform=_outer_centre,
             note="The paper gives 7 rules but no centres (errata 8a); our default is −3…3."),
    Ablation("sigma", "σ convention", "approximator.sigma_is", "σ = 2 read as", "variance", "std",
             categorical=True,
             note="The paper writes \"variance σ = 2\" (errata 8b); our default reads σ = 2 as the standard "
                  "deviation, `variance` uses a standard deviation of √2."),
    Ablation("dt", "Integration step dt", "sim.dt", "dt [s]", 0.01, 0.01, log_x=True,
             note="RK4 with the control law evaluated at every stage; the paper's step is 0.01 s."),
    Ablation("delay", "Delay amplitude", "delay.amplitude", "delay amplitude a in τ(t) = a sin t [s]", 0.04, 0.04,
             case="case2", note="Case 2 (delay on f₂, no hysteresis), so the delay's effect is alone; "
                                "`delay.negative=abs` (errata 6)."),
    Ablation("alpha", "Hysteresis α", "hysteresis.alpha", "α of (4)", 0.3, 0.3, log_x=True,
             note="Case 3 with c = B₁ = 1 as printed."),
    Ablation("c", "Hysteresis c", "hysteresis.c", "c of (4)", 1.0, 1.0,
             note="Case 3, α = 0.3, B₁ = 1: c > B₁ gives a real backlash (errata 7); c also scales the "
                  "actuator's gain (ω ≈ c·v on long monotone strokes)."),
    Ablation("b1", "Hysteresis B₁", "hysteresis.b1", "B₁ of (4)", 1.0, 1.0,
             note="Case 3, α = 0.3, c = 1: B₁ < c gives a real backlash."),
)}


# --------------------------------------------------------------------------- loading
def _canonical(value) -> str:
    return json.dumps(value, sort_keys=True)


@dataclass
class Point:
    setting: object
    cell: Tuple[str, str]
    values: Dict[str, float]  # mean over ok runs
    n_ok: int
    n_runs: int
    path: Path


def load(spec: Ablation, sweep_dir) -> Tuple[List[Point], dict]:
    """The points of one ablation sweep, and a config of it (for the page's setup lines)."""
    import yaml

    from .. import traces

    files = find_traces([sweep_dir])
    if not files:
        raise ReportError(f"no traces.h5 found under {sweep_dir}; run `make ablation-{spec.name}` first")
    points, rest_by_cell, rest_common = [], {}, {}
    first = None
    for f in files:
        try:
            meta, runs = traces.read_traces(f, datasets=False)
        except (OSError, KeyError, ValueError) as exc:
            raise ReportError(f"{f}: cannot read ({type(exc).__name__}: {exc})") from None
        cfg = yaml.safe_load(str(meta.get("config", ""))) or {}
        first = first or cfg
        raw = cfg_get(cfg, spec.key)
        if raw is None:
            raise ReportError(f"{f}: its config has no {spec.key}")
        setting = spec.transform(raw)
        cell = (str(cfg_get(cfg, "approximator.kind")), str(cfg_get(cfg, "controller.kind")))
        flat = {k: v for k, v in flatten({k: v for k, v in cfg.items() if k not in IGNORED}, _canonical).items()
                if k != spec.key and not k.startswith(spec.varies or ("\0",))}
        common = {k: v for k, v in flat.items() if not k.startswith(("approximator.", "controller."))}
        for store, key, value in ((rest_by_cell, cell, flat), (rest_common, "all", common)):
            ref = store.setdefault(key, (value, f))
            diff = sorted(k for k in set(ref[0]) | set(value) if ref[0].get(k) != value.get(k))
            if diff:
                raise ReportError(f"{f} and {ref[1]} differ in {', '.join(diff[:6])}, not only in {spec.key} "
                                  f"and the cell; remove the stray job or pass its own --dir")
        ok = [r for r in runs.values() if r["status"] == "ok"]
        values = {}
        for m in METRICS:
            base, i = m.split("_")
            vals = [float(np.atleast_1d(r["metrics"][base])[int(i) - 1]) for r in ok if base in r["metrics"]]
            values[m] = float(np.mean(vals)) if vals else math.nan
        if any(p.setting == setting and p.cell == cell for p in points):
            other = next(p.path for p in points if p.setting == setting and p.cell == cell)
            raise ReportError(f"{f} and {other} are the same setting {setting!r} and cell {'+'.join(cell)}")
        points.append(Point(setting, cell, values, len(ok), len(runs), f))
    return points, first or {}


def _settings(spec: Ablation, points: List[Point]) -> list:
    values = {p.setting for p in points}
    if spec.categorical:
        order = list(dict.fromkeys([spec.default, spec.paper]))
        return sorted(values, key=lambda v: (v not in order, order.index(v) if v in order else 0, str(v)))
    return sorted(values, key=float)


def _cells(points: List[Point]) -> List[Tuple[str, str]]:
    present = {p.cell for p in points}
    return [c for c in CELL_ORDER if c in present] + sorted(present - set(CELL_ORDER))


# --------------------------------------------------------------------------- text and figure
def _mark(spec: Ablation, s) -> str:
    marks = []
    if spec.paper is not None and s == spec.paper:
        marks.append("paper")
    if s == spec.default:
        marks.append("default")
    return f" ({', '.join(marks)})" if marks else ""


def sensitivity(points: List[Point], cell, metric) -> Optional[float]:
    """max/min of a cell's metric over the settings where it is finite (None: < 2 settings)."""
    v = np.array([p.values[metric] for p in points if p.cell == cell], dtype=float)
    v = v[np.isfinite(v) & (v > 0)]
    return float(v.max() / v.min()) if v.size >= 2 else None


def figure(spec: Ablation, points: List[Point]):
    from matplotlib.figure import Figure
    from matplotlib.ticker import FuncFormatter, LogLocator, NullLocator

    settings = _settings(spec, points)
    xs = {s: (i if spec.categorical else float(s)) for i, s in enumerate(settings)}
    fig = Figure(figsize=(14, 3.8), layout="constrained")
    axes = fig.subplots(1, len(METRICS))
    for ax, metric in zip(axes, METRICS):
        for cell in _cells(points):
            pts = sorted((p for p in points if p.cell == cell), key=lambda p: xs[p.setting])
            x = [xs[p.setting] for p in pts]
            y = [p.values[metric] for p in pts]
            ax.plot(x, y, label=LABEL.get(cell, "+".join(cell)), markersize=5, linewidth=1.3,
                    **STYLE.get(cell, {}))
            bad = [xs[p.setting] for p in pts if p.n_ok < p.n_runs]
            if bad:
                ax.plot(bad, [ax.get_ylim()[1]] * len(bad), "x", color=STYLE.get(cell, {}).get("color", "k"))
        finite = [p.values[metric] for p in points if np.isfinite(p.values[metric])]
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


def page(spec: Ablation, points: List[Point], cfg: dict, sweep_dir) -> str:
    settings = _settings(spec, points)
    cells = _cells(points)
    seeds = sorted({p.n_runs for p in points})
    paper = "not stated in the paper" if spec.paper is None else f"the paper's: **{spec.paper}**"
    parts = [
        f"# Ablation: {spec.title}",
        "",
        f"Generated by `it2exp-report ablation {spec.name}` from `{_shown(Path(sweep_dir))}`, the sweep of "
        f"`conf/experiment/ablation_{spec.name}.yaml`; regenerate sweep and page with "
        f"`make ablation-{spec.name}` (a rerun resumes finished jobs). Do not edit.",
        "",
        f"- Swept: `{spec.key}` → {spec.label}: {', '.join(str(s) for s in settings)} ({paper}; our default: "
        f"**{spec.default}**).",
        f"- Scenario: {spec.case} (`name: {cfg.get('name')}`), horizon {cfg_get(cfg, 'sim.horizon')} s, "
        f"dt {cfg_get(cfg, 'sim.dt')} s" + (" (swept)" if spec.key == "sim.dt" else "") + f", engine "
        f"`{cfg_get(cfg, 'sim.engine', 'compiled')}`, {'/'.join(map(str, seeds))} run(s) per point (no random "
        "source: the paper's deterministic scenario).",
        f"- Cells: {', '.join('`' + '+'.join(c) + '`' for c in cells)}. Metrics: IAE_i = ∫|e_i| dt, "
        "IAU_i = ∫|u_i| dt over the horizon (integral reading).",
        f"- {spec.note}" if spec.note else "",
        "",
        f"![{spec.name}]({spec.name}.png)",
        "",
        "## Values",
        "",
    ]
    body = []
    for cell in cells:
        for s in settings:
            p = next((q for q in points if q.cell == cell and q.setting == s), None)
            if p is None:
                continue
            ok = f"{p.n_ok}/{p.n_runs}" + (" diverged" if p.n_ok < p.n_runs else "")
            body.append([f"{s}{_mark(spec, s)}", "+".join(cell), ok] + [g(p.values[m]) for m in METRICS])
    parts.append(md_table(["setting", "cell", "ok runs"] + list(METRICS), body, ["l", "l", "r"] + ["r"] * 4))
    parts += ["## Sensitivity", "",
              "max / min of each metric over the settings (finite values only; 1 = no effect):", ""]
    body = [["+".join(c)] + [g(sensitivity(points, c, m), 3) for m in METRICS] for c in cells]
    parts.append(md_table(["cell"] + list(METRICS), body, ["l"] + ["r"] * 4))
    pair = [c for c in (("type1", "baseline"), ("it2", "iait2f")) if c in cells]
    if len(pair) == 2:
        parts += ["IT2 IAIT2F / type-1 [24] (it2+iait2f over type1+baseline) at each setting:", ""]
        body = []
        for s in settings:
            a = next((q for q in points if q.cell == pair[0] and q.setting == s), None)
            b = next((q for q in points if q.cell == pair[1] and q.setting == s), None)
            if a and b:
                body.append([f"{s}{_mark(spec, s)}"] + [g(b.values[m] / a.values[m] if a.values[m] else math.nan, 3)
                                                        for m in METRICS])
        parts.append(md_table(["setting"] + list(METRICS), body, ["l"] + ["r"] * 4))
    parts += ["## Sources", ""] + [f"- `{_shown(p.path)}`" for p in sorted(points, key=lambda p: str(p.path))] + [""]
    return "\n".join(parts)


def write_page(name: str, sweep_dir=None, out_dir=DEFAULT_OUT, figures: bool = True) -> dict:
    if name not in ABLATIONS:
        raise ReportError(f"unknown ablation {name!r}; known: {', '.join(ABLATIONS)}")
    spec = ABLATIONS[name]
    sweep_dir = Path(sweep_dir or Path(DEFAULT_ROOT) / name)
    points, cfg = load(spec, sweep_dir)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if figures:
        atomic_write_bytes(out / f"{name}.png", _png(figure(spec, points)))
    atomic_write_text(out / f"{name}.md", page(spec, points, cfg, sweep_dir))
    return {"spec": spec, "points": points, "page": out / f"{name}.md"}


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
                     ", ".join(str(p.setting) for p in sorted(points, key=lambda p: str(p.setting))
                               if p.cell == ("it2", "iait2f") and p.n_ok < p.n_runs) or "none",
                     f"{sum(p.n_ok < p.n_runs for p in points)}/{len(points)}"])
    parts.append(md_table(["ablation", "key", "case", "settings", "paper", "IAE_1 sensitivity it2+iait2f",
                           "IAE_1 sensitivity type1+baseline", "it2+iait2f diverges at", "diverged points"], body,
                          ["l", "l", "l", "l", "l", "r", "r", "l", "r"]))
    if missing:
        parts += ["", "Not run yet: " + ", ".join(f"`make ablation-{m}`" for m in missing)]
    return "\n".join(parts) + "\n"


def write_all(root=DEFAULT_ROOT, out_dir=DEFAULT_OUT, figures: bool = True) -> dict:
    """The page of every ablation whose sweep exists below `root`, and the index README.md."""
    results, missing = [], []
    for name in ABLATIONS:
        if find_traces([Path(root) / name]):
            results.append(write_page(name, Path(root) / name, out_dir, figures))
        else:
            missing.append(name)
    atomic_write_text(Path(out_dir) / "README.md", index(results, missing))
    return {"results": results, "missing": missing}
