"""`it2exp-report sweep DIR [--out DIR]`: a page for any multirun of it2exp-run.

The swept keys come from the jobs' `.hydra/overrides.yaml` (else from the configs that differ); per
setting and cell, `analyse` gives the runs, the diverged share and the medians, bands and means. How:
docs/report-beyond.md, "Sweep".
"""
from __future__ import annotations

import functools
import shlex
from pathlib import Path
from typing import Dict, List

import numpy as np
import pandas as pd
import yaml
from omegaconf import OmegaConf

from .. import runner, stats
from . import NO_FIGURES, Page, ReportError, arg, cfg_get
from .frame import CELL, DIVERGED, cell_stats, config_of, integral_metrics as metrics, runs
from .output import Output
from .render import interval, plain_log_ticks, png, render, shown, sig, with_interval

CELL_GROUPS = ("approximator", "controller", "experiment")
NOT_SWEPT = CELL_GROUPS + ("seeds", "n_jobs", "batch_size", "overwrite")
BAND = (5, 95)


PAGE = Page("sweep", 25, "a page for any multirun: the swept keys, per setting medians, intervals, diverged share", (
    arg("dir", metavar="DIR", help="the sweep directory (hydra.sweep.dir)"),
    arg("--out", help="output directory (default reports/sweeps/<DIR's name>)"),
    NO_FIGURES))


# --------------------------------------------------------------------------- what the jobs say
DAMAGED = "the job's provenance was edited or damaged: rerun it2exp-run into its directory"


def _hydra(traces_path, name: str):
    """(path, content) of the job's .hydra/<name> beside its traces.h5 (None without one); a ReportError
    naming it when it is not YAML."""
    path = Path(traces_path).parent / ".hydra" / name
    try:
        return path, yaml.safe_load(path.read_text(encoding="utf-8")) if path.is_file() else None
    except (yaml.YAMLError, UnicodeDecodeError) as exc:
        raise ReportError(f"{path}: not readable YAML ({type(exc).__name__}); {DAMAGED}") from None


def overrides_of(traces_path) -> List[str]:
    """The job's task overrides (`.hydra/overrides.yaml` beside its traces.h5), [] if none."""
    path, found = _hydra(traces_path, "overrides.yaml")
    if found is not None and not isinstance(found, list):
        raise ReportError(f"{path}: not a list of overrides; {DAMAGED}")
    return [str(o) for o in (found or [])]


def check_overrides(frame: pd.DataFrame) -> None:
    """ReportError when a job's overrides set a config key to another value than the config
    stored with its traces: its .hydra/ was edited, and the page's command (taken from the
    overrides) would not give its numbers. Groups, deletions and interpolations are not compared."""
    from hydra.core.override_parser.overrides_parser import OverridesParser

    parser = OverridesParser.create()
    for path, meta in frame.attrs["files"].items():
        for text in overrides_of(path):
            try:
                o = parser.parse_override(text)
            except Exception:  # noqa: BLE001 - Hydra's grammar errors have no common base here
                raise ReportError(f"{Path(path).parent}/.hydra/overrides.yaml: {text!r} is not an override; "
                                  f"{DAMAGED}") from None
            stored = cfg_get(meta["config"], o.key_or_group)
            value = None if o.is_delete() or o.is_sweep_override() else o.value()
            interpolated = isinstance(value, str) and "${" in value
            if value is None or stored is None or isinstance(stored, dict) or interpolated:
                continue
            if value != stored:
                raise ReportError(f"{Path(path).parent}/.hydra/overrides.yaml: {text!r}, but its traces were run "
                                  f"with {o.key_or_group}={stored!r}; {DAMAGED}")


def _split(override: str):
    key, _, value = override.partition("=")
    return key.lstrip("+~"), value


def _job_number(traces_path) -> int:
    """The job's hydra.job.num; 0 without one or for a single run (Hydra's MISSING, "???")."""
    path, found = _hydra(traces_path, "hydra.yaml")
    job = cfg_get(found, "hydra.job.num") if isinstance(found, dict) else None
    try:
        return 0 if job is None or job == "???" else int(job)
    except (TypeError, ValueError):
        raise ReportError(f"{path}: hydra.job.num is {job!r}, not a number; {DAMAGED}") from None


def command(files: List[str], sweep_dir) -> Dict[str, object]:
    """The it2exp-run overrides that give the jobs (values in the order of the jobs'
    numbers), and whether the jobs are the whole grid of them."""
    values: Dict[str, list] = {}
    jobs = sorted(files, key=lambda f: (_job_number(f), f))
    for f in jobs:
        for key, value in map(_split, overrides_of(f)):
            if value not in values.setdefault(key, []):
                values[key].append(value)
    if not values:
        return {"command": None, "values": {}, "full_grid": True, "grid_jobs": 0}
    parts = [shlex.quote(f"{k}={','.join(v)}") for k, v in values.items()]
    grid = int(np.prod([len(v) for v in values.values()]))
    return {"command": " ".join(parts + [shlex.quote(f"hydra.sweep.dir={shown(sweep_dir)}")]), "values": values,
            "full_grid": grid == len(jobs), "grid_jobs": grid}


def swept_keys(frame: pd.DataFrame, override_values: Dict[str, list]) -> List[str]:
    """The keys the sweep varies besides the cell: from the overrides, else from the configs."""
    keys = [k for k, v in override_values.items() if len(v) > 1 and k not in NOT_SWEPT and not k.startswith("hydra.")]
    if keys or override_values:
        return keys
    settings = frame.attrs["settings"]
    per_cell = frame.groupby(CELL)[settings].nunique(dropna=False).max() if settings else pd.Series(dtype=int)
    return [k for k in settings if not k.startswith(tuple(f"{g}." for g in CELL_GROUPS)) or per_cell[k] > 1]


def _setting(frame: pd.DataFrame, key: str) -> pd.Series:
    """Each run's value of `key`: the stored config's (a config key), else its job's override (a group)."""
    files = frame.attrs["files"]

    @functools.lru_cache(maxsize=None)
    def value(path: str):
        v = cfg_get(files[path]["config"], key)
        if v is None:
            v = dict(map(_split, overrides_of(path))).get(key)
        return yaml.safe_dump(v, default_flow_style=True).strip().removesuffix("...").strip() if isinstance(
            v, (list, dict)) else v
    return frame["path"].map(value)


#: What a stored config without a key (not written by it2exp-run) is read as: no randomness.
QUIET = {"plant": {"uncertainty": {}, "x0_noise_std": 0.0},
         "disturbance": {"kind": "none", "amplitude": 0.0, "noise_std": 0.0}}


def random_sources(cfg: dict) -> List[str]:
    """The random sources a stored config turns on (`runner.random_sources`), in words
    (templates/random_sources.j2; a source it has no words for is an error)."""
    full = OmegaConf.merge(QUIET, cfg)
    return render("random_sources.j2", keys=runner.random_sources(full), c=full).splitlines()


def random_text(frame: pd.DataFrame):
    """The random sources of the frame's files in words; None when every file has none."""
    by_file = {tuple(random_sources(m["config"])) for m in frame.attrs["files"].values()}
    if by_file == {()}:
        return None
    if len(by_file) == 1:
        return "; ".join(next(iter(by_file))) + ", drawn per seed"
    return "they differ between the jobs: " + " | ".join("; ".join(s) or "none" for s in sorted(by_file))


# --------------------------------------------------------------------------- analysis
def analyse(frame: pd.DataFrame, keys: List[str]) -> pd.DataFrame:
    """One row per (setting, cell) of the frame's `keys` columns (`frame.cell_stats`): runs, diverged, its
    share and Wilson interval, and per metric the median, p5, p95 over the finished runs and the mean
    with its bootstrap CI."""
    names = metrics(frame)
    columns = {f"{m}_{stat}": m + name for m in names for stat, name in (
        ("median", ""), ("p5", "_p5"), ("p95", "_p95"), ("mean", "_mean"), ("ci_low", "_mean_low"),
        ("ci_high", "_mean_high"))}
    points = cell_stats(frame, keys + CELL, names, BAND)[keys + CELL + DIVERGED + list(columns)]
    return points.rename(columns=columns).sort_values(keys + CELL, kind="stable", ignore_index=True)


# --------------------------------------------------------------------------- rendering
def shown_points(points: pd.DataFrame, keys: List[str], names: List[str]) -> pd.DataFrame:
    """The per-setting table: a column per key, the cell, the diverged share and per metric
    the median with its band and the mean with its interval."""
    shown_ = points[keys].astype(str)
    shown_["cell"] = points["approximator"] + "+" + points["controller"] + " (" + points["case"] + ")"
    shown_["diverged"] = [f"{r.diverged}/{r.runs} = {sig(r.diverged_share, 3)} "
                          f"{interval(r.diverged_low, r.diverged_high, sig, 2)}" for r in points.itertuples()]
    rows = [r for _, r in points.iterrows()]
    for m in names:
        shown_[f"{m} median [p{BAND[0]}, p{BAND[1]}]"] = [with_interval(r, m, ends=("_p5", "_p95")) for r in rows]
        shown_[f"{m} mean [95 % CI]"] = [with_interval(r, f"{m}_mean") for r in rows]
    return shown_


def figure(points: pd.DataFrame, keys: List[str], names: List[str], title: str = "", marks: Dict[str, str] = {}):
    """Per metric, the median and p5-p95 band of each cell against the setting (log y where the
    medians span more than a factor 20); and the diverged share. `marks`: a vertical line at
    each named setting (its label: the words beside it)."""
    from matplotlib.figure import Figure

    labels = list(dict.fromkeys(", ".join(str(v) for v in r) for r in points[keys].itertuples(index=False)))
    fig = Figure(figsize=(3.4 * (len(names) + 1), 3.6), layout="constrained")
    axes = fig.subplots(1, len(names) + 1, squeeze=False)[0]
    for cell, g in points.groupby(CELL, sort=False):
        x = [labels.index(", ".join(str(v) for v in r)) for r in g[keys].itertuples(index=False)]
        name = f"{cell[1]}+{cell[2]} ({cell[0]})"
        for ax, m in zip(axes, names):
            ax.errorbar(x, g[m], yerr=[g[m] - g[f"{m}_p5"], g[f"{m}_p95"] - g[m]], marker="o", capsize=3, label=name)
        axes[-1].errorbar(x, g["diverged_share"], marker="s", capsize=3, label=name,
                          yerr=[g["diverged_share"] - g["diverged_low"], g["diverged_high"] - g["diverged_share"]])
    for ax, m in zip(axes, names + ["diverged share"]):
        finite = points[m].to_numpy(float)[np.isfinite(points[m].to_numpy(float))] if m in points else []
        if len(finite) and finite.min() > 0 and finite.max() / finite.min() > 20:
            ax.set_yscale("log")
            plain_log_ticks(ax)
        for label, words in marks.items():
            if label in labels:
                ax.axvline(labels.index(label), color="0.4", linestyle="--", linewidth=1.0)
                ax.annotate(words, (labels.index(label), 1.0), xycoords=("data", "axes fraction"),
                            textcoords="offset points", xytext=(2, -10), fontsize=7)
        ax.set_xticks(range(len(labels)), labels, rotation=30, fontsize=7)
        ax.set_xlabel(", ".join(keys), fontsize=8)
        ax.set_title(m, fontsize=9)
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.suptitle(f"{title}median and p{BAND[0]}-p{BAND[1]} band over the seeds; diverged share with its Wilson "
                 "95 % interval", fontsize=9)
    return fig


def seeds_text(frame: pd.DataFrame) -> str:
    """The seeds of the jobs, in words."""
    seed_sets = sorted(set(frame.groupby("path")["seed"].agg(lambda s: tuple(sorted(s)))))
    if len(seed_sets) == 1:
        return f"{len(seed_sets[0])} per job (seeds {', '.join(map(str, seed_sets[0]))}), the same in every job"
    return f"they differ between the jobs ({', '.join(str(len(s)) for s in seed_sets)})"


def write(sweep_dir, out=None, figures: bool = True) -> dict:
    """README.md, points.csv and sweep.png of the multirun in `sweep_dir` into `out`."""
    out = Path(out or Path("reports/sweeps") / Path(sweep_dir).resolve().name)
    with Output(dirs=[out]) as output:
        frame = runs([sweep_dir])
        check_overrides(frame)
        files_ = sorted(frame["path"].unique())
        cmd = command(files_, sweep_dir)
        keys = swept_keys(frame, cmd["values"])
        if not keys:
            raise ReportError(f"{sweep_dir}: its jobs differ in no key besides the cell; nothing was swept")
        points = analyse(frame.assign(**{k: _setting(frame, k) for k in keys}), keys)
        names, cfg = metrics(frame), config_of(frame)
        files = {out / "points.csv": points.to_csv(index=False, float_format="%.10g")}
        if figures:
            files[out / "sweep.png"] = png(figure(points, keys, names))
        files[out / "README.md"] = render(
            "sweep.md.j2", varied=keys, source=shown(sweep_dir), out=shown(out), command=cmd["command"],
            full_grid=cmd["full_grid"], grid_jobs=cmd["grid_jobs"], jobs=len(files_),
            varied_values={k: list(dict.fromkeys(points[k].astype(str))) for k in keys},
            cells=[f"{c}/{a}/{k}" for c, a, k in dict.fromkeys(points[CELL].itertuples(index=False, name=None))],
            seeds=seeds_text(frame), random=random_text(frame), horizon=cfg_get(cfg, "sim.horizon"),
            dt=cfg_get(cfg, "sim.dt"), band=BAND, B=stats.DEFAULT_B, rng_seed=stats.DEFAULT_SEED,
            table=shown_points(points, keys, names),
            figure="sweep.png" if figures else None, sources=[shown(f) for f in files_])
        output.publish(files)
    return {"points": points, "keys": keys, "out": out, "command": cmd["command"]}


def main(args) -> str:
    r = write(args.dir, args.out, figures=not args.no_figures)
    return f"{', '.join(r['keys'])}: {len(r['points'])} points -> {r['out']}"
