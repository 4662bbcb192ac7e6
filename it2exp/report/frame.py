"""The report's one loader: every run below some paths as one pandas DataFrame (`runs`), and the
per-cell views the pages take of it. What a row holds and why every file is verified first:
docs/report.md, "The frame of runs"."""
from __future__ import annotations

import functools
import json
import os
from pathlib import Path
from typing import Iterable, List, Optional, Sequence, Tuple

import h5py
import numpy as np
import pandas as pd
import yaml

from .. import stats, traces
from ..config import flatten
from ..metrics import metric_column
from . import ReportError, cfg_get
from .cells import case_number

TRACES_NAME = "traces.h5"
CELL = ["case", "approximator", "controller"]
DIVERGED = ["runs", "diverged", "diverged_share", "diverged_low", "diverged_high"]
#: Config keys that are the cell or never change a run (left out of the varying columns).
NOT_SETTINGS = ("name", "approximator.kind", "controller.kind") + tuple(traces.HASH_IGNORED_KEYS)
#: The switches that make the paper's cases (Sec. 5.1-5.3) what they are: case 1 neither,
#: case 2 the delay, case 3 both; their values are those of conf/experiment/case<N>.yaml.
CASE_SWITCHES = ("delay.kind", "hysteresis.enabled")


def find_traces(paths: Iterable) -> List[Path]:
    """Every `traces.h5` at or below `paths`, sorted; symlinked directories are followed, each real
    directory and each file once."""
    found, seen = {}, set()
    for p in map(Path, paths):
        if p.is_file():
            found.setdefault(p.resolve(), p)
        for root, dirs, names in (os.walk(p, followlinks=True) if p.is_dir() else ()):
            real = os.path.realpath(root)
            if real in seen:
                dirs[:] = []  # a link back up the tree, or a second link to one directory
                continue
            seen.add(real)
            if TRACES_NAME in names and os.path.isfile(os.path.join(root, TRACES_NAME)):
                found.setdefault(Path(root, TRACES_NAME).resolve(), Path(root, TRACES_NAME))
    return sorted(found.values())


@functools.lru_cache(maxsize=None)
def paper_case_switches(number: int) -> tuple:
    """The CASE_SWITCHES of `experiment=case<number>`, as composed by Hydra."""
    from omegaconf import OmegaConf

    from ..compose import compose

    cfg = OmegaConf.to_container(compose([f"experiment=case{number}"]), resolve=True)
    return tuple(cfg_get(cfg, k) for k in CASE_SWITCHES)


def case_of(cfg: dict, path) -> str:
    """A file's case, its config's `name`; ReportError when the name says paper case N (1-3) and
    its switches are not case N's (`name` is outside the config hash, so it could mislabel runs)."""
    name = str(cfg.get("name", "default"))
    number = case_number(name)
    if number not in (1, 2, 3) or is_case(cfg, number):
        return name
    raise ReportError(f"{path}: name: {name} says case {number}, but its config ({switches(cfg)}) is "
                      f"{actual_case(cfg)}; the report files runs by their config, so rerun with the name "
                      "of their case")


def is_case(cfg: dict, number: int) -> bool:
    """Whether a config's CASE_SWITCHES are case `number`'s; a switch it lacks is not checked."""
    ours = (cfg_get(cfg, k) for k in CASE_SWITCHES)
    return all(o is None or o == p for o, p in zip(ours, paper_case_switches(number)))


def switches(cfg: dict) -> str:
    return ", ".join(f"{k}={cfg_get(cfg, k)}" for k in CASE_SWITCHES)


def actual_case(cfg: dict) -> str:
    return next((f"case{n}" for n in (1, 2, 3) if is_case(cfg, n)), "none of the paper cases")


def _hashable(value):
    """A config leaf as a groupable value (lists become tuples)."""
    return tuple(_hashable(v) for v in value) if isinstance(value, list) else value


def _read_file(path: Path) -> tuple[dict, pd.DataFrame]:
    """(root attributes with `config` parsed, metrics frame) of one file, verified (`traces.verify`)."""
    try:
        with h5py.File(path, "r") as h5:
            meta = traces.read_meta(h5)
        if "config" not in meta:
            raise ReportError(f"{path}: no root attribute 'config'")
        # verified before the config is parsed: an edited config (YAML that does not parse
        # too) is named as an edit; the metrics, statuses and seeds are a cache of the data
        traces.verify(path)
        meta["config"] = yaml.safe_load(str(meta["config"])) or {}
        return meta, traces.metrics_frame(path)
    except traces.TracesInvalid as exc:
        first = exc.problems[0] if exc.problems[0].startswith(str(path)) else f"{path}: {exc.problems[0]}"
        more = f" (and {len(exc.problems) - 1} more)" if len(exc.problems) > 1 else ""
        raise ReportError(f"{first}{more}; the file is damaged or was edited: rerun it2exp-run into "
                          f"{path.parent} to redo the runs") from None
    except (OSError, KeyError, ValueError, yaml.YAMLError) as exc:  # unreadable / truncated / not HDF5
        raise ReportError(f"{path}: cannot read ({type(exc).__name__}: {exc})") from None


def runs(paths: Sequence) -> pd.DataFrame:
    """One row per complete run below `paths` (run or sweep directories, or traces.h5 files), sorted
    by cell and seed; `attrs["files"]` maps each path to its root attributes, `attrs["settings"]`
    lists the config keys that differ between the files (each a column). ReportError: a path is
    missing, no file is found, a file is unreadable or damaged, two files hold the same run, or two
    code versions (`code_fingerprint`) computed them."""
    paths = list(paths)
    missing = [str(p) for p in paths if not Path(p).exists()]
    if missing:
        raise ReportError(f"{', '.join(missing)}: {'does' if len(missing) == 1 else 'do'} not exist")
    files = find_traces(paths)
    if not files:
        shown = ", ".join(str(p) for p in paths) or "(no path given)"
        dangling = sorted(str(q) for p in map(Path, paths) if p.is_dir() for q in p.rglob("*")
                          if q.is_symlink() and not q.exists())
        why = f" ({len(dangling)} symlinks below point nowhere, e.g. {dangling[0]})" if dangling else ""
        raise ReportError(f"no {TRACES_NAME} found under {shown}{why}")
    metas, frames, flat = {}, [], {}
    for f in files:
        meta, frame = _read_file(f)
        metas[str(f)], cfg = meta, meta["config"]
        flat[str(f)] = flatten(cfg)
        frames.append(frame.assign(path=str(f), case=case_of(cfg, f), code_fingerprint=meta.get("code_fingerprint"),
                                   approximator=str((cfg.get("approximator") or {}).get("kind", "?")),
                                   controller=str((cfg.get("controller") or {}).get("kind", "?"))))
    leaves = pd.DataFrame([{k: json.dumps(v) for k, v in c.items() if k not in NOT_SETTINGS} for c in flat.values()])
    settings = [k for k in sorted(leaves.columns) if leaves[k].nunique(dropna=False) > 1]
    frame = pd.concat([fr.assign(**{k: [_hashable(flat[str(f)].get(k))] * len(fr) for k in settings})
                       for fr, f in zip(frames, files)], ignore_index=True)
    lead = ["path", "run_id", "seed", "status", "diverged_time"] + CELL + settings
    frame = frame[lead + [c for c in frame.columns if c not in lead]]
    key = CELL + settings + ["seed"]
    dup = frame[frame.duplicated(key, keep=False)]
    if len(dup):
        first = dup.iloc[0]
        where = sorted(dup[(dup[key] == first[key]).all(axis=1)]["path"].unique())
        raise ReportError(f"two trace files are the same cell {'/'.join(first[CELL])} (seed {first['seed']}): "
                          f"{' and '.join(where)}; pass a narrower directory")
    versions = frame.groupby("code_fingerprint", dropna=False)["path"].first().sort_values()
    if len(versions) > 1:  # a page's numbers (a cell's median, two cells side by side) are of one code
        raise ReportError(f"{' and '.join(versions.iloc[:2])} were computed by {len(versions)} code versions "
                          "(code_fingerprint); rerun the older runs with it2exp-run, which recomputes them")
    frame = frame.sort_values(CELL + ["seed", "path"], kind="stable", ignore_index=True)
    frame.attrs["files"], frame.attrs["settings"] = metas, settings
    return frame


def config_of(frame: pd.DataFrame, path: Optional[str] = None) -> dict:
    """The stored config of the file `path` (default: the frame's first run)."""
    return frame.attrs["files"][frame["path"].iloc[0] if path is None else path]["config"]


@functools.lru_cache(maxsize=64)
def _datasets(path: str, stamp: tuple, names: tuple) -> dict:
    """The datasets `names` of every run of a file; `stamp` (mtime, size) keys the cache, so a
    file rewritten since (a resumed run) is read again."""
    _, stored = traces.read_traces(path, datasets=list(names))
    out = {}
    for rid, run in stored.items():
        data = {k: np.asarray(v, dtype=float) for k, v in run["datasets"].items()}
        for k in data.keys() - {"t"} if "t" in data else ():  # one output stored as (T,): pages index channels
            data[k] = data[k].reshape(len(data["t"]), -1)
        out[rid] = data
    return out


def traces_of(rows: pd.DataFrame, names: Sequence[str] = ("t", "y", "y_ref", "u")) -> List[dict]:
    """The datasets `names` of each run in `rows`, in row order (read once per file and cached)."""
    stamps = {p: (Path(p).stat().st_mtime_ns, Path(p).stat().st_size) for p in rows["path"].unique()}
    return [_datasets(path, stamps[path], tuple(names))[rid] for path, rid in zip(rows["path"], rows["run_id"])]


def one_config_per_cell(frame: pd.DataFrame) -> pd.DataFrame:
    """`frame`, refused (ReportError) when the files of one cell hold different configs:
    a page of one study over several files (seed batches) needs them to be one cell."""
    settings = frame.attrs["settings"]
    counts = frame.groupby(CELL, dropna=False)[settings].nunique(dropna=False).max(axis=1) if settings else []
    if len(counts) and (counts > 1).any():
        key = counts[counts > 1].index[0]  # the first cell whose files differ
        files = sorted(frame[(frame[CELL] == pd.Series(key, index=CELL)).all(axis=1)]["path"].unique())
        raise ReportError(f"{' and '.join(files[:2])} are both cell {'/'.join(key)} but hold different "
                          "configs; pass directories of one study")
    return frame


def load(paths) -> pd.DataFrame:
    """The runs below `paths` as the pages of one study read them: one config per cell."""
    return one_config_per_cell(runs(paths))


# --------------------------------------------------------------------------- per cell
def config_value(frame: pd.DataFrame, dotted: str, default=None) -> pd.Series:
    """The config value `dotted` of each run's file, aligned with `frame`'s rows."""
    files = frame.attrs["files"]
    return frame["path"].map(lambda p: cfg_get(files[p]["config"], dotted, default))


def case_names(frame: pd.DataFrame) -> List[str]:
    """The frame's case names, paper cases first in numeric order, then the others alphabetically."""
    return sorted(frame["case"].unique().tolist(), key=lambda n: (case_number(n) is None, case_number(n) or 0, n))


def cell_runs(frame: pd.DataFrame, case, cell) -> pd.DataFrame:
    """The runs of one cell, by case number (int) or case name (str); empty when absent."""
    same_case = frame["case"].map(case_number) == case if isinstance(case, int) else frame["case"] == case
    return frame[same_case & (frame["approximator"] == cell[0]) & (frame["controller"] == cell[1])]


def cells(frame: pd.DataFrame) -> pd.DataFrame:
    """One row per cell (indexed by CELL): its file, runs, ok and diverged runs, paper cases first."""
    out = frame.assign(ok=frame["status"] == "ok").groupby(CELL, sort=False).agg(
        path=("path", "first"), runs=("seed", "size"), ok=("ok", "sum"))
    out["diverged"] = out["runs"] - out["ok"]
    rank = {name: i for i, name in enumerate(case_names(frame))}
    return out.loc[sorted(out.index, key=lambda k: (rank[k[0]], k))]


def cell_stats(frame: pd.DataFrame, by: List[str], metrics: Sequence[str], band: Sequence[float] = (),
               **bootstrap) -> pd.DataFrame:
    """The pages' one per-cell analysis: a row per group of `by` (in the frame's order) with its DIVERGED
    columns (runs, diverged ones, their share and Wilson interval) and per metric `stats.describe` as
    `<metric>_<n|n_missing|mean|std|median|ci_low|ci_high>` over the finished runs (a diverged run's value
    counts as missing, whatever its file holds) and their percentiles `band` as `<metric>_p<q>`."""
    rows = []
    for key, g in frame.groupby(by, sort=False, dropna=False):
        ok, n = g[g["status"] == "ok"], len(g)
        row = dict(zip(by, key), **dict(zip(DIVERGED, (n, n - len(ok), (n - len(ok)) / n,
                                                       *stats.wilson_interval(n - len(ok), n)))))
        for m in metrics:
            described = stats.describe(g[m].where(g["status"] == "ok").to_numpy(float), **bootstrap)
            row.update({f"{m}_{k}": v for k, v in described.items()})
            v = ok[m].to_numpy(float)
            row.update(zip([f"{m}_p{q:g}" for q in band], np.percentile(v, band) if len(v) else [np.nan] * len(band)))
        rows.append(row)
    return pd.DataFrame(rows)


def paired_runs(a: pd.DataFrame, b: pd.DataFrame, metrics: Sequence[str]) -> Tuple[pd.DataFrame, pd.DataFrame]:
    """(a, b): two cells' runs over the seeds both have, indexed by seed in ascending order, empty
    when they share none (a diverged run's `metrics` count as missing, as in cell_stats)."""
    common = sorted(set(a["seed"]) & set(b["seed"]))
    return tuple(x.assign(**{m: x[m].where(x["status"] == "ok") for m in metrics}).set_index("seed").loc[common]
                 for x in (a, b))


def paired_stats(a: pd.DataFrame, b: pd.DataFrame, metrics: Sequence[str], **bootstrap) -> dict:
    """Per metric, `stats.paired` of b's runs against a's (`paired_runs`)."""
    a, b = paired_runs(a, b, metrics)
    return {m: stats.paired(a[m].to_numpy(float), b[m].to_numpy(float), **bootstrap) for m in metrics}


def integral_metrics(frame: pd.DataFrame) -> List[str]:
    """IAE_1.., IAU_1..: the per-output integrals stored, IAE first, by channel."""
    cols = [c for c in frame.columns if c.startswith(("IAE_", "IAU_")) and c[4:].isdigit()]
    return sorted(cols, key=lambda c: (c[:3] != "IAE", int(c[4:])))


def channels(frame: pd.DataFrame, rows: pd.DataFrame) -> int:
    """m, the outputs of a cell's runs: the output names of its file, else its IAE columns."""
    if rows.empty:
        return 0
    names = np.atleast_1d(frame.attrs["files"][rows["path"].iloc[0]].get("output_names", []))
    if len(names):
        return len(names)
    return sum(1 for c in rows.columns if c.startswith("IAE_") and c[4:].isdigit() and rows[c].notna().any())


def reading(frame: pd.DataFrame, rows: pd.DataFrame) -> str:
    """What Table 1's IAE/IAU are taken to be for a cell (config `errata.metric`, errata item 8)."""
    if rows.empty:
        return "integral"
    return str(cfg_get(config_of(frame, rows["path"].iloc[0]), "errata.metric", "integral"))


def table_values(frame: pd.DataFrame, rows: pd.DataFrame, kind: str) -> np.ndarray:
    """IAE or IAU of every ok run of a cell, (ok runs, m), in the config's reading: the integral
    (`IAE_i`) or its time mean (`IAE_mean_i`); NaN where it is not stored."""
    m = channels(frame, rows)
    name = kind if reading(frame, rows) != "mean" else f"{kind}_mean"
    cols = [metric_column(name, i + 1) for i in range(m)]
    return rows[rows["status"] == "ok"].reindex(columns=cols).to_numpy(dtype=float).reshape(-1, m)


def horizon(frame: pd.DataFrame, rows: pd.DataFrame) -> float:
    """A cell's horizon: its config's `sim.horizon`, else the end of its longest trace."""
    h = cfg_get(config_of(frame, rows["path"].iloc[0]), "sim.horizon")
    return float(h) if h is not None else max(float(r["t"][-1]) for r in traces_of(rows, ("t",)))


def representative(rows: pd.DataFrame) -> pd.DataFrame:
    """The run a figure draws for a cell: the lowest seed among its ok runs (else among all), one row."""
    ok = rows[rows["status"] == "ok"]
    return (ok if len(ok) else rows).sort_values(["seed", "run_id"]).iloc[:1]
