"""The `traces.h5` schema: one file per run directory, written by the runner, read by the report.

Layout (a contract, docs/design.md "The traces.h5 contract")::

    /                       attributes:
        config              the resolved config as YAML (str)
        config_hash         sha256 of the config minus the keys that do not change results
                            (HASH_IGNORED_KEYS), see `config_hash`
        schema_version      int (SCHEMA_VERSION)
        output_names, output_units, input_names, input_units, state_names, state_units
                            lists of str (from it2exp.experiment.describe)
        dt, horizon         float
        seeds               int array: the seeds of the complete runs in the file
        code_fingerprint    hash of the sources that compute the numbers, of the last writer
                            (it2exp.runner.code_fingerprint); every run in the file has it
        created_by          "it2exp-run <version>"
    /runs/<run_id>          one group per run, run_id = run_id(seed) = "seed_000007"
        datasets            t (T,), y (T,m), y_ref (T,m), u (T,m) commanded,
                            u_applied (T,m) after the hysteresis, x (T,n), x_hat (T,n),
                            and whatever else the simulator returns (theta0_hat (T,), ...);
                            each with HDF5's fletcher32 checksum, verified whenever it is read
        attributes          seed (int), status ("ok" | "diverged"), diverged_time (float,
                            nan when ok), one attribute per metric (IAE (m,), IAU (m,), ...),
                            metric_names (list of str), code_fingerprint (str, the sources
                            that computed it), run_digest (sha256 of the seed, status,
                            diverged_time, metrics and datasets: `run_digest`), and
                            complete=True, written last: a group without it is a
                            half-written run and is ignored.

Functions: `write_meta`, `write_run` (used by the runner, the one writer), `read_traces`,
`completed_seeds`, `metrics_frame` (used by the runner and the report), `damaged_runs`,
`config_hash`, `run_id`, `run_digest`.
A dataset whose bytes changed on disk raises `CorruptRun` naming the file, run and dataset.

`verify(path)` (the runner's resume and the report call it) checks a file against itself:
the config attribute against config_hash, every complete run's seed, status, digest and
metrics (recomputed from its traces where they were recorded at every step) and the root
`seeds` against the runs; it raises `TracesInvalid` listing what does not hold.
`problems(path)` returns that list, `run_problems(group, dt)` one run's part of it.
"""
from __future__ import annotations

import hashlib
import json
import os
import zlib
from typing import Iterable, Mapping

import h5py
import numpy as np

# 2: every run carries a run_digest (files of version 1 are verified without it).
SCHEMA_VERSION = 2
RUNS = "runs"
# The file format the writer opens with: HDF5 1.8's. 1.10's would keep a checksummed
# dataset (chunked, one chunk) 4 % smaller, but its superblock marks the file open for
# writing until it is closed, so the file a killed writer leaves could not be opened to
# resume (h5py: "file is already open for write"); 1.8's flushed file opens as it is.
LIBVER = ("v108", "latest")
_ONE_CHUNK_MAX = 2**30  # HDF5 chunks are limited to 4 GiB; larger traces get h5py's chunking
# Config keys that never change a run's result: left out of `config_hash`, so rerunning
# with more seeds, other parallelism or another study name resumes in the same directory.
HASH_IGNORED_KEYS = ("seeds", "n_jobs", "batch_size", "overwrite", "name")
# Run-group attributes that are not metrics.
RESERVED_ATTRS = ("seed", "status", "diverged_time", "complete", "metric_names", "code_fingerprint", "run_digest")
STATUSES = ("ok", "diverged")
META_LIST_KEYS = ("output_names", "output_units", "input_names", "input_units", "state_names", "state_units")


class CorruptRun(OSError):
    """A run's dataset fails its checksum (or cannot be decoded): the file was damaged."""


class TracesInvalid(ValueError):
    """A traces file that does not agree with itself (`verify`); `problems` lists why."""

    def __init__(self, path, problems: list[str]):
        shown = "; ".join(problems[:3]) + (f"; ... ({len(problems)} problems)" if len(problems) > 3 else "")
        super().__init__(f"{path}: {shown}")
        self.path, self.problems = str(path), list(problems)


def run_id(seed: int) -> str:
    """The group name of a run: ``seed_000007``."""
    return f"seed_{int(seed):06d}"


def _plain(cfg) -> dict:
    """A config (DictConfig or mapping) as a plain, resolved dict."""
    try:
        from omegaconf import DictConfig, OmegaConf
    except ImportError:  # pragma: no cover - omegaconf is a dependency
        DictConfig = ()
    if isinstance(cfg, DictConfig):
        return OmegaConf.to_container(cfg, resolve=True)
    return json.loads(json.dumps(dict(cfg)))


def normalise(value):
    """A plain config value with every int as a float, for comparing two configs (the hash,
    and the keys in which two configs differ): a schema field typed Any may hold 20 or 20.0
    for the same matrix. Mappings and sequences are normalised element by element; bools,
    None and strings (option enums among them) are kept as they are."""
    if isinstance(value, bool) or value is None or isinstance(value, str):
        return value
    if isinstance(value, (int, float)):
        return float(value)
    if isinstance(value, Mapping):
        return {str(k): normalise(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [normalise(v) for v in value]
    return value


# Keys added to the schema after runs existed, with the value that changes no result: a key
# at that value is left out of the hash, so directories written before it resume.
HASH_NEUTRAL = {("plant", "_target_"): None, ("controller", "_target_"): None, ("controller", "params"): {}}


def config_hash(cfg, ignored: Iterable[str] = HASH_IGNORED_KEYS) -> str:
    """sha256 (hex) of the resolved config without the top-level keys in `ignored` and the
    keys of HASH_NEUTRAL at their neutral value."""
    plain = {k: v for k, v in _plain(cfg).items() if k not in set(ignored)}
    for (group, key), neutral in HASH_NEUTRAL.items():
        if isinstance(plain.get(group), dict) and key in plain[group] and plain[group][key] == neutral:
            plain[group] = {k: v for k, v in plain[group].items() if k != key}
    text = json.dumps(normalise(plain), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def _attr(value):
    """An h5py attribute value as plain Python (str, list of str, float, int, array)."""
    if isinstance(value, bytes):
        return value.decode()
    if isinstance(value, np.ndarray):
        if value.dtype.kind in "OSU":
            return [v.decode() if isinstance(v, bytes) else str(v) for v in value.tolist()]
        return value
    if isinstance(value, np.generic):
        return value.item()
    return value


def write_meta(h5: h5py.File, *, config: str, config_hash: str, meta: Mapping | None = None, **extra) -> None:
    """Root attributes: the config YAML, its hash, the schema version, `describe()` metadata."""
    h5.attrs["config"] = config
    h5.attrs["config_hash"] = config_hash
    h5.attrs["schema_version"] = SCHEMA_VERSION
    for key, value in {**dict(meta or {}), **extra}.items():
        if isinstance(value, (list, tuple)) and all(isinstance(v, str) for v in value):
            h5.attrs.create(key, list(value), dtype=h5py.string_dtype())
        else:
            h5.attrs[key] = value


def write_run(h5: h5py.File, result: Mapping, attrs: Mapping | None = None) -> str:
    """Write one result of `run_batch` as /runs/<run_id>; `complete` last, then flush.

    `attrs`: extra run attributes (the runner adds `code_fingerprint`). A group of the
    same id (a half-written run of an interrupted writer) is replaced. Returns the run id.
    """
    rid = run_id(result["seed"])
    digest = run_digest(result["seed"], result["status"], result.get("diverged_time", np.nan),
                        result.get("metrics", {}), result["datasets"])
    runs = h5.require_group(RUNS)
    if rid in runs:
        del runs[rid]
    group = runs.create_group(rid)
    for name, data in result["datasets"].items():
        data = np.asarray(data)
        if data.ndim == 0 or data.size == 0:  # fletcher32 needs a chunked layout, which these cannot have
            group.create_dataset(name, data=data)
        else:
            group.create_dataset(name, data=data, fletcher32=True,
                                 chunks=data.shape if data.nbytes <= _ONE_CHUNK_MAX else True)
    group.attrs["seed"] = int(result["seed"])
    group.attrs["status"] = str(result["status"])
    group.attrs["diverged_time"] = float(result.get("diverged_time", np.nan))
    names = []
    for name, value in result.get("metrics", {}).items():
        if name in RESERVED_ATTRS:
            raise ValueError(f"metric name {name!r} collides with a reserved run attribute")
        group.attrs[name] = np.asarray(value, dtype=float)
        names.append(name)
    group.attrs.create("metric_names", names, dtype=h5py.string_dtype())
    for name, value in dict(attrs or {}).items():
        group.attrs[name] = value
    group.attrs["run_digest"] = digest
    group.attrs["complete"] = True
    h5.flush()
    return rid


def run_digest(seed, status, diverged_time, metrics: Mapping, datasets: Mapping) -> str:
    """sha256 (hex) of what a run says: its seed, status, diverged_time, metrics and datasets
    (names, dtypes, shapes, and the CRC-32 of their bytes: a third of sha256's cost on a
    run's traces). HDF5's fletcher32 checksum catches damaged bytes but not an edit made
    through h5py, which rewrites the checksum; this digest catches both (an edit, not an
    attack: whoever recomputes it can forge it)."""
    h = hashlib.sha256(json.dumps([int(seed), str(status), repr(float(diverged_time))]).encode())
    for name in sorted(metrics):
        h.update(f"\0metric\0{name}\0".encode() + np.ascontiguousarray(metrics[name], dtype=float).tobytes())
    for name in sorted(datasets):
        a = np.ascontiguousarray(datasets[name])
        h.update(f"\0dataset\0{name}\0{a.dtype.str}\0{a.shape}\0{zlib.crc32(memoryview(a).cast('B'))}".encode())
    return h.hexdigest()


def _recomputed_metrics(datasets: Mapping, diverged: bool) -> dict[str, np.ndarray]:
    """The metrics of `it2exp.metrics.tracking_metrics` from a run's stored traces (all nan
    for a diverged run, as the runner stores them)."""
    from .metrics import tracking_metrics

    values = tracking_metrics(datasets["t"], datasets["y"], datasets["y_ref"], datasets["u"])
    return {k: np.full_like(v, np.nan) if diverged else v for k, v in values.items()}


def run_problems(group: h5py.Group, dt: float | None = None, digested: bool = True) -> list[str]:
    """Why a complete run group cannot be believed ([] when it can): its name, seed and
    status disagree, a dataset fails its checksum, its run_digest does not match (with
    `digested`: files of SCHEMA_VERSION >= 2), or a metric differs from the one recomputed
    from its traces (when they were recorded at every step of `dt`: a metric of a coarser
    record is integrated by the loop, and only the digest vouches for it)."""
    rid = group.name.rsplit("/", 1)[-1]
    attrs = {k: _attr(v) for k, v in group.attrs.items()}
    try:
        seed, status, diverged_time = int(attrs["seed"]), str(attrs["status"]), float(attrs["diverged_time"])
        names = attrs.get("metric_names", [])
        names = [names] if isinstance(names, str) else list(names)
        metrics = {name: np.asarray(attrs[name], dtype=float) for name in names}
    except (KeyError, TypeError, ValueError) as exc:
        return [f"run {rid}: a missing or malformed attribute ({type(exc).__name__}: {exc})"]
    found = []
    if rid != run_id(seed):
        found.append(f"run {rid}: its seed attribute is {seed}")
    if status not in STATUSES:
        found.append(f"run {rid}: status {status!r} is not one of {', '.join(STATUSES)}")
    elif (status == "ok") != bool(np.isnan(diverged_time)):
        found.append(f"run {rid}: status {status!r} with diverged_time {diverged_time}")
    try:
        datasets = {name: _read_dataset(group, name) for name in group}
    except CorruptRun as exc:
        return found + [str(exc)]
    t = datasets.get("t")
    fine = dt is not None and t is not None and t.size > 1 and np.allclose(np.diff(t), dt, rtol=1e-9, atol=0)
    if fine and {"y", "y_ref", "u"} <= set(datasets):  # first: it names the metric
        for name, value in _recomputed_metrics(datasets, status == "diverged").items():
            if name in metrics and not np.allclose(metrics[name], value, rtol=1e-12, atol=0, equal_nan=True):
                found.append(f"run {rid}: {name} is {metrics[name].tolist()}, its traces give {value.tolist()}")
    if digested and attrs.get("run_digest") != run_digest(seed, status, diverged_time, metrics, datasets):
        found.append(f"run {rid}: its attributes or datasets were changed after it was written "
                     "(run_digest does not match)")
    return found


def problems(path, recompute: bool = True) -> list[str]:
    """What in the traces file `path` does not agree with itself ([] for a sound file): the
    config attribute against config_hash, the schema version, each complete run
    (`run_problems`; `recompute` False: without recomputing its metrics), each run's
    code_fingerprint against the root one, and the root `seeds` against the complete runs
    (a deleted run group, a run never listed)."""
    from omegaconf import OmegaConf

    found = []
    with h5py.File(path, "r") as h5:
        meta = read_meta(h5)
        version = meta.get("schema_version")
        if version not in range(1, SCHEMA_VERSION + 1):
            return [f"schema_version {version!r} is not one this code reads (1..{SCHEMA_VERSION})"]
        try:
            config = OmegaConf.to_container(OmegaConf.create(meta["config"]), resolve=True)
            if not isinstance(config, dict) or config_hash(config) != meta.get("config_hash"):
                found.append("the config attribute does not match config_hash (edited after the run)")
        except Exception as exc:  # a missing, unparsable or unresolvable config attribute
            found.append(f"the config attribute is not a readable config ({type(exc).__name__}: "
                         f"{' '.join(str(exc).split())[:120]})")
        runs = [g for g in (h5[RUNS].values() if RUNS in h5 else ()) if _is_complete(g)]
        dt = meta.get("dt")
        for group in runs:
            found += run_problems(group, float(dt) if recompute and dt is not None else None, digested=version >= 2)
            fingerprint = _attr(group.attrs.get("code_fingerprint"))
            if fingerprint != meta.get("code_fingerprint"):
                found.append(f"run {group.name.rsplit('/', 1)[-1]}: computed by code {fingerprint}, "
                             f"the file by {meta.get('code_fingerprint')}")
        listed = sorted(int(s) for s in np.atleast_1d(meta.get("seeds", [])))
        present = sorted(int(g.attrs["seed"]) for g in runs if "seed" in g.attrs)
        if listed != present:
            missing, extra = sorted(set(listed) - set(present)), sorted(set(present) - set(listed))
            if missing:
                found.append(f"the root seeds list {_seeds_text(missing)} with no complete run (deleted?)")
            if extra:
                found.append(f"runs of seeds {_seeds_text(extra)} are not in the root seeds")
    return found


def _seeds_text(seeds: list[int], limit: int = 8) -> str:
    return ", ".join(map(str, seeds[:limit])) + (f", ... ({len(seeds)})" if len(seeds) > limit else "")


def verify(path, recompute: bool = True) -> None:
    """Raise `TracesInvalid` naming what in the traces file `path` does not hold (`problems`);
    the file's metrics, statuses and seeds can be believed when it returns."""
    found = problems(path, recompute)
    if found:
        raise TracesInvalid(path, found)


def _is_complete(group, match: Mapping | None = None) -> bool:
    """A finished run group (and, with `match`, one whose attributes have these values)."""
    if not (isinstance(group, h5py.Group) and bool(group.attrs.get("complete", False))):
        return False
    return all(_attr(group.attrs.get(k)) == v for k, v in dict(match or {}).items())


def _read_run(group: h5py.Group, datasets) -> dict:
    attrs = {k: _attr(v) for k, v in group.attrs.items()}
    names = attrs.get("metric_names", [])
    if isinstance(names, str):
        names = [names]
    out = {
        "seed": int(attrs["seed"]),
        "status": str(attrs["status"]),
        "diverged_time": float(attrs.get("diverged_time", np.nan)),
        "metrics": {name: np.asarray(attrs[name], dtype=float) for name in names},
    }
    if datasets is True:
        wanted = list(group.keys())
    elif datasets is False or datasets is None:
        wanted = []
    else:
        wanted = [name for name in datasets if name in group]
    out["datasets"] = {name: _read_dataset(group, name) for name in wanted}
    return out


def _read_dataset(group: h5py.Group, name: str) -> np.ndarray:
    try:
        return group[name][()]
    except OSError as exc:  # HDF5 reports a fletcher32 mismatch as a failed read filter
        detail = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise CorruptRun(f"{group.file.filename}: run {group.name.rsplit('/', 1)[-1]}: dataset {name} "
                         f"fails its checksum ({detail})") from None


def damaged_runs(path) -> dict[str, str]:
    """run_id -> why, for the complete runs of `path` whose datasets do not read back intact."""
    damaged = {}
    with h5py.File(path, "r") as h5:
        for rid, group in (h5[RUNS].items() if RUNS in h5 else ()):
            if not _is_complete(group):
                continue
            try:
                for name in group:
                    _read_dataset(group, name)
            except CorruptRun as exc:
                damaged[rid] = str(exc)
    return damaged


def read_meta(h5: h5py.File) -> dict:
    """The root attributes as plain Python values."""
    return {key: _attr(value) for key, value in h5.attrs.items()}


def read_traces(path, datasets=True) -> tuple[dict, dict]:
    """(meta, runs) of a traces file; only complete runs, ordered by seed.

    meta: the root attributes (`config` YAML text, `config_hash`, names/units, dt, ...).
    runs: run_id -> {"seed", "status", "diverged_time", "metrics": {name: (m,)},
    "datasets": {name: array}}; `datasets` = True (all), False (none) or names to load.
    """
    with h5py.File(path, "r") as h5:
        meta = read_meta(h5)
        runs = {}
        if RUNS in h5:
            groups = [(rid, g) for rid, g in h5[RUNS].items() if _is_complete(g)]
            for rid, group in sorted(groups, key=lambda item: int(item[1].attrs["seed"])):
                runs[rid] = _read_run(group, datasets)
    return meta, runs


def completed_seeds(path, match: Mapping | None = None) -> list[int]:
    """Sorted seeds of the complete runs in `path` ([] when the file does not exist);
    with `match`, only runs whose attributes have these values (e.g. a code_fingerprint)."""
    if not os.path.exists(path):
        return []
    with h5py.File(path, "r") as h5:
        if RUNS not in h5:
            return []
        return sorted(int(g.attrs["seed"]) for g in h5[RUNS].values() if _is_complete(g, match))


def metrics_frame(path):
    """One row per complete run: run_id, seed, status, diverged_time, then every metric,
    a metric of shape (m,) spread over columns <name>_1 … <name>_m (1-based channels)."""
    import pandas as pd

    from .metrics import metric_column

    _, runs = read_traces(path, datasets=False)
    rows = []
    for rid, run in runs.items():
        row = {"run_id": rid, "seed": run["seed"], "status": run["status"], "diverged_time": run["diverged_time"]}
        for name, value in run["metrics"].items():
            value = np.asarray(value, dtype=float)
            if value.ndim == 0:
                row[name] = float(value)
            else:
                for i, v in enumerate(value.ravel(), start=1):
                    row[metric_column(name, i)] = float(v)
        rows.append(row)
    columns = ["run_id", "seed", "status", "diverged_time"]
    return pd.DataFrame(rows, columns=None if rows else columns)


def is_readable(path) -> bool:
    """True when `path` opens as an HDF5 file carrying a config_hash."""
    try:
        with h5py.File(path, "r") as h5:
            return "config_hash" in h5.attrs
    except (OSError, KeyError, ValueError):
        return False


__all__ = [
    "SCHEMA_VERSION", "HASH_IGNORED_KEYS", "run_id", "config_hash", "write_meta", "write_run",
    "read_meta", "read_traces", "completed_seeds", "metrics_frame", "is_readable",
    "damaged_runs", "CorruptRun", "TracesInvalid", "run_digest", "run_problems", "problems", "verify",
]
