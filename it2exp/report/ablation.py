"""Ablation pages: the sweep analysis (`sweep.analyse`) of one ablation, its setting marked.

    it2exp-report ablation NAME [--dir experiments/ablations/NAME] [--out reports/ablations]
    it2exp-report ablation --all [--root experiments/ablations] [--out reports/ablations]

What is the ablation's own (its setting, its words in ablations.yaml, the refusals, the index):
docs/report-beyond.md, "Ablations".
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Dict, Tuple

import numpy as np
import pandas as pd
import yaml

from ..compose import conf_dir
from . import NO_FIGURES, Page, ReportError, arg, sweep
from .calibration import spread_of
from .cells import CELLS, TYPE1, TYPE2, case_number
from .frame import actual_case, config_of, config_value, find_traces, is_case, runs, switches
from .output import Output
from .render import png, render, shown, sig

DEFAULT_ROOT = "experiments/ablations"
DEFAULT_OUT = "reports/ablations"
TRANSFORMS = {"n_rules": len, "spread": spread_of}
PAGES = yaml.safe_load(Path(__file__).with_name("ablations.yaml").read_text(encoding="utf-8"))
CELL = ["approximator", "controller"]


@dataclass(frozen=True)
class Ablation:
    """One ablation: its sweep (from its `conf/experiment/ablation_<name>.yaml`) and its page's words."""
    name: str
    case: str  # the experiment the sweep file builds on (its first default)
    swept: str  # the override the sweep varies besides the cell (a key or a config group)
    key: str  # dotted key of the stored config that holds the setting
    title: str
    label: str  # what the setting is, in words
    paper: object = None  # the paper's setting (None: the paper does not state it)
    default: object = None  # our default reading (the value `it2exp-run experiment=<case>` uses)
    transform: str = ""  # a TRANSFORMS name: stored config value -> setting
    categorical: bool = False
    note: str = ""
    varies: Tuple[str, ...] = ()  # prefixes of keys that change with the setting besides `key`

    def setting(self, value):
        return TRANSFORMS[self.transform](value) if self.transform else value

    def order(self, settings) -> list:
        """The settings as the page lists them: numeric order, or (categorical) default and paper first."""
        first = list(dict.fromkeys([self.default, self.paper])) if self.categorical else []
        return sorted(set(settings), key=lambda v: (v not in first, first.index(v) if v in first else 0,
                                                    str(v) if self.categorical else float(v)))

    def mark(self, setting) -> str:
        marks = [w for w, v in (("paper", self.paper), ("default", self.default)) if v is not None and v == setting]
        return f" ({', '.join(marks)})" if marks else ""


def _ablation(path: Path) -> Ablation:
    """The ablation a sweep file declares: the case it builds on, the override it sweeps (the
    one that is not the cell) and, from PAGES, what its page calls them."""
    name = path.stem.removeprefix("ablation_")
    cfg = yaml.safe_load(path.read_text(encoding="utf-8"))
    swept = next(k for k in cfg["hydra"]["sweeper"]["params"] if k not in CELL)
    words = {"key": swept, "title": name, "label": swept, **PAGES.get(name, {})}
    return Ablation(name=name, case=cfg["defaults"][0], swept=swept,
                    **{**words, "varies": tuple(words.get("varies", ()))})


def _ablations() -> Dict[str, Ablation]:
    """Every conf/experiment/ablation_*.yaml, in the order of PAGES, then by name."""
    found = {p.stem.removeprefix("ablation_"): p for p in (conf_dir() / "experiment").glob("ablation_*.yaml")}
    return {n: _ablation(found[n]) for n in [n for n in PAGES if n in found] + sorted(set(found) - set(PAGES))}


ABLATIONS: Dict[str, Ablation] = _ablations()


def load(spec: Ablation, sweep_dir) -> Tuple[pd.DataFrame, pd.DataFrame]:
    """(points, runs frame) of one ablation sweep: `sweep.analyse` per (setting, cell), in the
    page's order (cells as cells.CELLS, settings numeric or, categorical, default first)."""
    if not find_traces([sweep_dir]):
        raise ReportError(f"no traces.h5 found under {sweep_dir}; run `make ablation-{spec.name}` first")
    frame = runs([sweep_dir])
    sweep.check_overrides(frame)
    _refuse_other_case(spec, frame)
    _refuse_strays(spec, frame)
    raw = config_value(frame, spec.key)
    if raw.isna().any():
        raise ReportError(f"{frame['path'][raw.isna()].iloc[0]}: its config has no {spec.key}")
    points = sweep.analyse(frame.assign(setting=raw.map(spec.setting)), ["setting"])
    settings = spec.order(points["setting"])
    cells = list(zip(points["approximator"], points["controller"]))
    rank = {c: k for k, c in enumerate(CELLS + tuple(sorted(set(cells) - set(CELLS))))}
    points = points.assign(_cell=[rank[c] for c in cells], _setting=points["setting"].map(settings.index))
    return points.sort_values(["_cell", "_setting"], ignore_index=True).drop(columns=["_cell", "_setting"]), frame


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
    settings = [k for k in frame.attrs["settings"] if not k.startswith((spec.key,) + spec.varies)]
    per_cell = [k for k in settings if k.startswith(("approximator.", "controller."))]
    odd = [k for k in settings if k not in per_cell]
    if per_cell:
        mixed = frame.groupby(CELL)[per_cell].nunique(dropna=False).max() > 1
        odd += [k for k in per_cell if mixed[k]]
    if odd:
        files = frame.groupby(config_value(frame, odd[0]).map(json.dumps))["path"].first().sort_values()
        raise ReportError(f"{files.iloc[0]} and {files.iloc[1]} differ in {', '.join(sorted(odd)[:6])}, not only "
                          f"in {spec.key} and the cell; remove the stray job or pass its own --dir")


def sensitivity(points: pd.DataFrame) -> pd.DataFrame:
    """Per cell and metric, max / min over the settings of its finite positive medians (NaN: < 2)."""
    def spread(v):
        v = v[np.isfinite(v) & (v > 0)]
        return v.max() / v.min() if len(v) >= 2 else np.nan
    return points.groupby(CELL, sort=False)[sweep.metrics(points)].agg(spread)


def tables(spec: Ablation, points: pd.DataFrame) -> Dict[str, pd.DataFrame]:
    """The page's tables: the values per (setting, cell), the sensitivity, and it2+iait2f over
    type1+baseline per setting (when both cells were run)."""
    names = sweep.metrics(points)
    cell = points["approximator"] + "+" + points["controller"]
    values = pd.DataFrame({"setting": points["setting"].map(lambda s: f"{s}{spec.mark(s)}"), "cell": cell,
                           "ok runs": [f"{r.runs - r.diverged}/{r.runs}" + (" diverged" if r.diverged else "")
                                       for r in points.itertuples()], **{m: points[m].map(sig) for m in names}})
    sens = sensitivity(points)
    out = {"pair": None, "values": values, "sensitivity": pd.DataFrame(
        {"cell": [f"{a}+{c}" for a, c in sens.index], **{m: sens[m].map(lambda v: sig(v, 3)) for m in names}})}
    a, b = (points[(points["approximator"] == c[0]) & (points["controller"] == c[1])].set_index("setting")[names]
            for c in (TYPE1, TYPE2))
    if len(a) and len(b):
        common = [s for s in b.index if s in a.index]
        ratio = (b.loc[common] / a.loc[common].where(a.loc[common] != 0)).map(lambda v: sig(v, 3))
        out["pair"] = pd.DataFrame({"setting": [f"{s}{spec.mark(s)}" for s in common], **ratio.reset_index(drop=True)})
    return out


def page(spec: Ablation, points: pd.DataFrame, frame: pd.DataFrame, sweep_dir) -> str:
    """<name>.md: templates/ablation.md.j2 filled from the sweep's points."""
    files = sorted(frame["path"].unique())
    return render("ablation.md.j2", spec=spec, source=shown(sweep_dir), cfg=config_of(frame),
                  by_make=all(f"experiment=ablation_{spec.name}" in sweep.overrides_of(f) for f in files),
                  command=sweep.command(files, sweep_dir)["command"], random=sweep.random_text(frame),
                  settings=[str(s) for s in spec.order(points["setting"])], seeds=sorted(set(points["runs"])),
                  cells=[f"`{a}+{c}`" for a, c in dict.fromkeys(zip(points["approximator"], points["controller"]))],
                  sources=[shown(f) for f in files], **tables(spec, points))


def figure(spec: Ablation, points: pd.DataFrame):
    """The sweep's figure of the ablation's points, the paper's and our default setting marked."""
    marks = {str(spec.paper): "paper" if spec.paper != spec.default else "paper = default",
             str(spec.default): "paper = default" if spec.paper == spec.default else "default"}
    order = spec.order(points["setting"])
    points = points.sort_values("setting", key=lambda s: s.map(order.index), kind="stable")
    return sweep.figure(points.assign(setting=points["setting"].astype(str), case=spec.case),
                        ["setting"], sweep.metrics(points), f"Ablation: {spec.title} ({spec.case}): ",
                        {k: v for k, v in marks.items() if k != "None"})


def _page_files(name: str, sweep_dir, out: Path, figures: bool) -> dict:
    if name not in ABLATIONS:
        raise ReportError(f"unknown ablation {name!r}; known: {', '.join(ABLATIONS)}")
    spec, sweep_dir = ABLATIONS[name], Path(sweep_dir or Path(DEFAULT_ROOT) / name)
    points, frame = load(spec, sweep_dir)
    files = {out / f"{name}.png": png(figure(spec, points))} if figures else {}
    files[out / f"{name}.md"] = page(spec, points, frame, sweep_dir)
    return {"spec": spec, "points": points, "page": out / f"{name}.md", "files": files}


def write_page(name: str, sweep_dir=None, out_dir=DEFAULT_OUT, figures: bool = True) -> dict:
    """`<out_dir>/<name>.md` (and .png) of one ablation's sweep."""
    with Output(dirs=[out_dir]) as output:
        r = _page_files(name, sweep_dir, Path(out_dir), figures)
        output.publish(r["files"])
    return r


def index(results, missing) -> str:
    """README.md: a row per ablation page, its IAE_1 sensitivity and where it diverges."""
    rows = []
    for r in results:
        spec, points = r["spec"], r["points"]
        sens = sensitivity(points)["IAE_1"]
        cell = points["approximator"] + "+" + points["controller"]
        iait2f = points[(cell == "it2+iait2f") & (points["diverged"] > 0)]
        rows.append({"ablation": f"[{spec.title}]({spec.name}.md)", "key": f"`{spec.key}`", "case": spec.case,
                     "settings": ", ".join(str(s) for s in spec.order(points["setting"])),
                     "paper": "" if spec.paper is None else str(spec.paper),
                     "IAE_1 sensitivity it2+iait2f": sig(sens.get(TYPE2), 3),
                     "IAE_1 sensitivity type1+baseline": sig(sens.get(TYPE1), 3),
                     "it2+iait2f diverges at": ", ".join(sorted(map(str, iait2f["setting"]))) or "none",
                     "diverged points": f"{int((points['diverged'] > 0).sum())}/{len(points)}"})
    return render("ablations.md.j2", table=pd.DataFrame(rows), missing=missing)


def write_all(root=DEFAULT_ROOT, out_dir=DEFAULT_OUT, figures: bool = True) -> dict:
    """The page of every ablation whose sweep exists below `root`, and the index README.md."""
    out = Path(out_dir)
    with Output(dirs=[out]) as output:
        results = [_page_files(n, Path(root) / n, out, figures) for n in ABLATIONS if find_traces([Path(root) / n])]
        missing = [n for n in ABLATIONS if n not in {r["spec"].name for r in results}]
        files = {path: text for r in results for path, text in r["files"].items()}
        output.publish({**files, out / "README.md": index(results, missing)})
    return {"results": results, "missing": missing}


PAGE = Page("ablation", 20, "an ablation page, or --all of them", (
    arg("name", nargs="?", help=f"one of {', '.join(ABLATIONS)}"),
    arg("--all", action="store_true", help="every ablation whose sweep exists, and the index"),
    arg("--dir", help="the sweep directory (default experiments/ablations/NAME)"),
    arg("--root", default=DEFAULT_ROOT, help="where --all looks for the sweeps"),
    arg("--out", default=DEFAULT_OUT),
    NO_FIGURES))


def main(args) -> str:
    if bool(args.name) == bool(args.all):
        raise ReportError("ablation: give one ablation NAME or --all")
    if args.name:
        r = write_page(args.name, args.dir, args.out, not args.no_figures)
        return f"{args.name}: {len(r['points'])} points -> {r['page']}"
    r = write_all(args.root, args.out, not args.no_figures)
    return (f"{len(r['results'])} pages" + (f", not run: {', '.join(r['missing'])}" if r["missing"] else "")
            + f" -> {args.out}")
