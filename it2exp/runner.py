"""`it2exp-run`: the Hydra entry point. Compose a config, check it, simulate its seeds, write traces.

Flow of one job (`execute`):

1. `preflight`: `it2exp.experiment.check(cfg)` (every check that needs no simulation),
   the memory and disk the job needs (`job_size`, the delay's history and a disturbance
   bank among them) fit the machine, every seed's per-run draws are valid, the output
   directory takes a file, no other `it2exp-run` is writing it, it holds only files
   it2exp-run writes (`check_dir`), and no `traces.h5` / `traces.h5.tmp` / `.hydra/` of a
   *different* config (refused unless `overwrite=true`). Any failure prints one line,
   ``error: <key>: <constraint>``, and exits with code 2 (`as_config_error`: an exception
   of a check that is not a ConfigError too). For a single run this happens in the
   `Preflight` callback, before Hydra creates the directory; for a multirun the callback
   checks every job (`check_sweep`) before any starts, and holds the sweep directory's
   lock. Hydra writes no `.hydra/` (hydra.output_subdir=null): the job writes it once its
   traces.h5 is complete (`write_provenance`), so it always describes the traces beside
   it. A config Hydra cannot compose is one line too (`_run_and_report`). The job then
   holds the directory's writer lock (`writer_lock`, an flock that dies with the
   process) until it ends.
2. Resume (`recover`): the complete runs of a leftover `traces.h5.tmp` (an interrupted
   writer) and of an existing `traces.h5` (same config, e.g. fewer seeds; not with
   overwrite=true) that verify (`traces.run_problems`) and were computed by this code
   (`code_fingerprint` of COMPUTING_SOURCES) are copied into a fresh `traces.h5.tmp`; any
   other complete run is set aside in `traces.set-aside.h5`, never deleted; a
   half-written run group (no ``complete`` attribute) is dropped.
3. The remaining seeds are cut into batches of `batch_size`, simulated by
   `experiment.run_batch` on min(`n_jobs`, number of batches) workers (in this process
   when that is 1): threads (the engine releases the GIL), after the engine is compiled
   or loaded once in this process. This process is the only HDF5 writer and flushes
   every run as it arrives.
4. `traces.h5.tmp` is renamed to `traces.h5` (with overwrite=true too: the old file is
   replaced only now); `metrics.csv` (one row per run) and `.hydra/` are written.

Faults: SIGTERM and Ctrl-C end the job with one line, the complete runs kept in
`traces.h5.tmp` for the next run to resume (the worker threads die with the process; a
launcher's worker process is sent SIGTERM when its sweep dies, `_end_with_parent`); a
full disk is one line too (`error: <dir>: no space left ...`): the space of each run is
reserved before HDF5 writes it (`reserve`). Exit codes: conf/hydra/help/it2exp.yaml.

No module-level mutable state a job reads across jobs: joblib's launcher reuses worker
processes (`_NEW_SWEEP_DIRS` and `_SWEEP_SIGNAL` are the sweep process's own, read only by
`main`; `_JOB_SIGNAL` is reset by `_interruptible` at each job's start).
"""
from __future__ import annotations

import concurrent.futures as cf
import contextlib
import ctypes
import errno
import fcntl
import functools
import hashlib
import logging
import os
import re
import shutil
import signal
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any, Iterator

import hydra
from hydra.core.hydra_config import HydraConfig
from hydra.errors import CompactHydraException
from hydra.experimental.callback import Callback
from hydra.types import RunMode
from omegaconf import DictConfig, ListConfig, OmegaConf, open_dict

from . import traces
from . import compose
from .config import AppConfig, ConfigError, flatten, seed_count, seed_list

log = logging.getLogger(__name__)

TRACES = "traces.h5"
TMP = "traces.h5.tmp"
RECOVER = "traces.h5.tmp.new"  # a fresh temporary file being filled from leftovers
METRICS = "metrics.csv"
SET_ASIDE = "traces.set-aside.h5"  # complete runs of other code, or damaged, kept out of traces.h5
LOCK = ".it2exp-run.lock"  # flock'ed by the job writing the directory; holds its pid
HYDRA_DIR = ".hydra"  # the job's provenance, written by `write_provenance` once traces.h5 is
HYDRA_FILES = ("config.yaml", "hydra.yaml", "overrides.yaml")
LOG = "it2exp-run.log"  # Hydra's job log (hydra.job.name in conf/config.yaml)
# Names it2exp-run writes into a run directory; anything else there is not ours (`check_dir`).
OWN_FILES = (TRACES, TMP, RECOVER, METRICS, METRICS + ".part", SET_ASIDE, LOCK, HYDRA_DIR, LOG)
SWEEP_FILES = ("multirun.yaml", ".submitit", LOCK)  # and the jobs' directories
# Exit codes: the one table is in conf/hydra/help/it2exp.yaml (`--help`) and the README;
# tests/test_reliability_exit_codes.py checks every row. 128+N: ended by signal N.
EXIT_FAULT = 1  # a full disk, a failed multirun job, an unexpected error in a job
EXIT_CONFIG_ERROR = 2  # bad input or a refused directory, before any work (one line)
# A steady progress line when stderr is not a terminal (CI, SLURM), in seconds.
PROGRESS_INTERVAL = 15.0
SIM_THREADS = "it2exp-sim"  # the name prefix of the threads that run the engine
FLUSH_HOOK = "IT2EXP_FLUSH_FIFO"  # tests: a FIFO told of every flushed batch (`_tell_flushed`)


def conf_dir() -> str:
    """The primary config directory ($IT2EXP_CONF_DIR or `conf/` beside the package)."""
    return str(compose.conf_dir())


def typed_config(container) -> DictConfig:
    """A plain (resolved) config dict back to a typed DictConfig, as Hydra composes it."""
    return OmegaConf.merge(OmegaConf.structured(AppConfig), container)


def _task_config(config: DictConfig) -> DictConfig:
    """The job config without its `hydra` node (what the task function receives)."""
    task = OmegaConf.masked_copy(config, [k for k in config.keys() if k != "hydra"])
    return task


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


def report_error(exc: ConfigError) -> None:
    print(f"error: {exc.key}: {_one_line(exc.constraint)}", file=sys.stderr, flush=True)


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return _one_line(text.splitlines()[0]) if text else type(exc).__name__


def as_config_error(exc: Exception, key: str = "config") -> ConfigError:
    """The ConfigError an exception raised while checking a config stands for: OmegaConf's
    errors name their key (an interpolation that cannot resolve, `${oc.env:UNSET}`; a value
    that is missing, `~plant`); any other is a value that passed the checks and failed in
    them (a MemoryError, an overflow), named under `key`."""
    from omegaconf.errors import MissingMandatoryValue, OmegaConfBaseException

    if isinstance(exc, ConfigError):
        return exc
    if isinstance(exc, MissingMandatoryValue):
        return ConfigError(exc.full_key or key, "must be set: it has no default (was its group removed, as by ~plant?)")
    if isinstance(exc, OmegaConfBaseException):
        return ConfigError(getattr(exc, "full_key", None) or key, _first_line(exc))
    return ConfigError(key, f"checking the config failed ({type(exc).__name__}: {_first_line(exc)[:200]}); "
                            "a value in it is out of the range this code handles")


@contextlib.contextmanager
def _exit_on_config_error(key: str = "config"):
    """One line and exit code 2 for any exception raised before any work: Hydra turns an
    exception of a callback into a warning and runs the job anyway, so none may escape. A
    signal meanwhile escapes as `Interrupted`, even when what it raised was dropped and an
    error followed, or nothing did (`_interruptible`, `_stop_if_signalled`)."""
    try:
        with _interruptible():
            yield
            _stop_if_signalled()
    except Exception as exc:  # noqa: BLE001 - see above
        report_error(_interpolating_override(exc, sys.argv[1:], as_config_error(exc, key)))
        sys.exit(EXIT_CONFIG_ERROR)


# ----- preflight ------------------------------------------------------------------------
def ensure_writable(path: Path, key: str) -> None:
    """Prove that `path`, or the nearest of its parents that exists when it does not yet,
    takes a file (works for root, where access(2) says yes to everything); nothing is left
    behind, so a job refused later leaves no directory."""
    try:
        where = _existing_ancestor(path)
    except OSError as exc:  # a name too long for the file system
        raise ConfigError(key, f"must be a usable directory name; {exc.strerror or exc}") from None
    try:
        fd, probe = tempfile.mkstemp(prefix=".write-probe-", dir=where)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise ConfigError(key, f"must be a writable directory; {path} cannot be created: "
                               f"no file can be written in {where} ({exc.strerror or exc})") from None


def _differing_keys(stored_yaml: str, container: dict, limit: int = 6) -> str:
    try:
        stored = OmegaConf.to_container(OmegaConf.create(stored_yaml), resolve=True)
    except Exception:  # an unparsable stored config: nothing to compare
        return ""
    ignored = set(traces.HASH_IGNORED_KEYS)
    a = {k: v for k, v in flatten({k: v for k, v in stored.items() if k not in ignored}, traces.normalise).items()}
    b = {k: v for k, v in flatten({k: v for k, v in container.items() if k not in ignored}, traces.normalise).items()}
    keys = sorted(k for k in set(a) | set(b) if a.get(k, "<unset>") != b.get(k, "<unset>"))
    if not keys:
        return ""
    more = f", ... ({len(keys)} keys)" if len(keys) > limit else ""
    return f" (differs in {', '.join(keys[:limit])}{more})"


def check_existing(out_dir: Path, container: dict, key: str) -> None:
    """Refuse a traces file of another config in `out_dir` (the caller skips this on overwrite)."""
    digest = traces.config_hash(container)
    how = f"pass overwrite=true to replace it, or choose another {key}"
    for name in (TRACES, TMP):
        path = out_dir / name
        if not path.exists():
            continue
        if not traces.is_readable(path):
            if name == TRACES:
                raise ConfigError(key, f"{path} exists but is not a readable traces file; {how}")
            continue  # an unreadable leftover temporary file is ours to discard
        meta = traces.read_traces(path, datasets=False)[0]
        if meta.get("config_hash") != digest:
            diff = _differing_keys(meta.get("config", ""), container)
            raise ConfigError(key, f"{path} holds runs of a different config{diff}; {how}")


def _stored_config_hash(path: Path) -> str | None:
    """config_hash of a saved config YAML (.hydra/config.yaml), None when it is not one."""
    try:
        stored = OmegaConf.to_container(OmegaConf.load(path), resolve=True)
    except Exception:  # unparsable, or an interpolation only its own job could resolve
        return None
    return traces.config_hash(stored) if isinstance(stored, dict) else None


def check_dir(out_dir: Path, container: dict, key: str, overwrite: bool) -> None:
    """Refuse a run directory that holds files it2exp-run does not write (someone else's
    metrics.csv, a sweep's multirun.yaml, notes), a `.hydra/` that is not a job's
    provenance, or, unless `overwrite`, the provenance of another config or a metrics.csv
    without its traces.h5 (of no job this one could resume)."""
    if not out_dir.is_dir():
        return
    how = f"choose another {key}"
    names = set(os.listdir(out_dir))
    foreign = sorted(names - set(OWN_FILES) - {n for n in names if n.startswith(".write-probe-")})
    hydra_dir = out_dir / HYDRA_DIR
    if hydra_dir.exists():
        inside = set(os.listdir(hydra_dir)) if hydra_dir.is_dir() else {"?"}
        foreign += [f"{HYDRA_DIR}/{n}" for n in sorted(inside - set(HYDRA_FILES))]
    if foreign:
        shown = ", ".join(foreign[:5]) + (f", ... ({len(foreign)})" if len(foreign) > 5 else "")
        raise ConfigError(key, f"{out_dir} holds files it2exp-run did not write ({shown}); {how}")
    if overwrite:
        return
    how = f"pass overwrite=true to replace them, or {how}"
    provenance = hydra_dir / "config.yaml"
    if provenance.exists() and _stored_config_hash(provenance) != traces.config_hash(container):
        raise ConfigError(key, f"{provenance} is the provenance of a different config; {how}")
    if (out_dir / METRICS).exists() and not (out_dir / TRACES).exists():
        raise ConfigError(key, f"{out_dir / METRICS} has no {TRACES} beside it (not this job's); {how}")


def write_provenance(out_dir: Path, files: dict[str, str]) -> None:
    """Write the job's .hydra/ files (Hydra's own names and contents; conf/config.yaml sets
    hydra.output_subdir=null, so Hydra writes none) beside a finished traces.h5: the
    provenance always describes the traces in the directory, never a job refused or failed."""
    target = out_dir / HYDRA_DIR
    target.mkdir(exist_ok=True)
    for name, text in files.items():
        _replace_text(target / name, lambda p, text=text: p.write_text(text))


def provenance_files(cfg: DictConfig, hc) -> dict[str, str]:
    """The three files Hydra's run_job would write into .hydra/ for this job."""
    return {"config.yaml": OmegaConf.to_yaml(cfg),
            "hydra.yaml": OmegaConf.to_yaml(OmegaConf.create({"hydra": OmegaConf.to_container(hc)})),
            "overrides.yaml": OmegaConf.to_yaml(OmegaConf.create(list(hc.overrides.task)))}


# ----- the job's size -------------------------------------------------------------------
# Per-run arrays the simulator returns and the traces file stores, in floats per recorded
# step: t, theta0_hat, theta1_norm, theta2_norm; y, y_ref, u, u_applied (m each); x, x_hat (n each).
_GIB = 2.0**30
_RUN_OVERHEAD = 40 * 1024  # a run group's attributes, chunk B-trees (HDF5 1.8 format: ~33 KiB) and checksums


def run_bytes(cfg, n: int, m: int) -> int:
    """Bytes of one run's traces (as stored, and as the simulator holds them)."""
    steps = int(round(cfg.sim.horizon / cfg.sim.dt))
    recorded = steps // int(cfg.sim.record_every) + 1
    return 8 * recorded * (4 + 4 * m + 2 * n) + _RUN_OVERHEAD


def _delay_key(cfg) -> str | None:
    """The key holding the largest delay tau_0 of (2), None without a delay."""
    return {"constant": "delay.tau", "sinusoidal": "delay.amplitude"}.get(str(cfg.delay.kind))


def history_bytes(cfg, n: int) -> int:
    """Bytes of one run's state history kept for the delay (tau_0 / dt steps of x)."""
    key = _delay_key(cfg)
    if key is None:
        return 0
    tau0 = abs(float(OmegaConf.select(cfg, key)))
    return int(8 * n * (tau0 / float(cfg.sim.dt) + 3))


def job_size(cfg, n_runs: int) -> tuple[int, int]:
    """(disk, memory) bytes a job of `n_runs` runs needs: every run's traces on disk; in
    memory the batches in flight (2 per worker, each held three times: the engine's block
    of traces, its per-run traces and the per-run results), plus the measurement noise
    drawn for every simulation step of a batch and the delay's state history."""
    from .experiment import describe

    d = describe(cfg)
    n, m = len(d["state_names"]), len(d["output_names"])
    per_run = run_bytes(cfg, n, m)
    steps = int(round(cfg.sim.horizon / cfg.sim.dt))
    noise = 8 * (steps + 1) * m if cfg.disturbance.noise_std > 0 else 0
    batch = min(int(cfg.batch_size), n_runs)
    workers = min(int(cfg.n_jobs), -(-n_runs // batch))
    in_flight = min(2 * workers, -(-n_runs // batch))
    return n_runs * per_run, in_flight * batch * (3 * per_run + noise + history_bytes(cfg, n))


def available_memory() -> int:
    """MemAvailable of /proc/meminfo (what can be allocated without swapping), else free pages."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")


def _existing_ancestor(path: Path) -> Path:
    while not path.exists() and path != path.parent:
        path = path.parent
    return path


def _size(nbytes: float) -> str:
    return f"{nbytes / _GIB:.3g} GiB" if nbytes >= 0.1 * _GIB else f"{nbytes / 2**20:.3g} MiB"


def check_size(cfg, n_runs: int, out_dir: Path, key: str) -> None:
    """Refuse a job whose traces do not fit the disk of `out_dir` or whose batches do not fit
    the memory available, naming the figures and the knob to turn."""
    disk, memory = job_size(cfg, n_runs)
    free_memory = available_memory()
    dist = cfg.disturbance
    if str(dist.kind) == "sinusoids" and dist.amplitude > 0:
        bank = 3 * 8 * len(cfg.reference.amplitude) * int(dist.n_components)  # a run's frequencies, phases, weights
        if bank > free_memory:
            raise ConfigError("disturbance.n_components", f"{dist.n_components} sinusoids per output need "
                              f"~{_size(bank)} of memory per run, {_size(free_memory)} is available")
    delay = _delay_key(cfg)
    if delay is not None and history_bytes(cfg, 1) > free_memory:  # even for a single state
        raise ConfigError(delay, f"a delay of {OmegaConf.select(cfg, delay)} s keeps that much state history "
                          f"at sim.dt={cfg.sim.dt}: ~{_size(history_bytes(cfg, 1))} of memory per run, "
                          f"{_size(free_memory)} is available")
    if memory > free_memory:
        one_run_memory = job_size(OmegaConf.merge(cfg, {"batch_size": 1, "n_jobs": 1}), 1)[1]
        if one_run_memory > free_memory:
            raise ConfigError("sim.horizon", f"one run needs ~{_size(one_run_memory)} of memory, "
                              f"{_size(free_memory)} is available; shorten sim.horizon or raise sim.record_every")
        raise ConfigError("batch_size", f"{cfg.batch_size} runs per batch on {cfg.n_jobs} workers need "
                          f"~{_size(memory)} of memory, {_size(free_memory)} is available; "
                          "lower batch_size or n_jobs, or raise sim.record_every")
    free_disk = shutil.disk_usage(_existing_ancestor(out_dir)).free
    if disk > free_disk:
        raise ConfigError("seeds", f"{n_runs} runs need ~{_size(disk)} on disk, {_size(free_disk)} is free "
                          f"for {key}={out_dir}; lower seeds or sim.horizon, raise sim.record_every, "
                          "or choose another directory")


# ----- the writer lock --------------------------------------------------------------------
def _holder(path: Path) -> str:
    try:
        return path.read_text().strip() or "unknown"
    except OSError:
        return "unknown"


@contextlib.contextmanager
def writer_lock(out_dir: Path, key: str) -> Iterator[None]:
    """Hold the single-writer lock of `out_dir` (an flock on its lock file, released by the
    kernel when the process ends, however it ends: no stale lock is ever left to clear)."""
    path = out_dir / LOCK
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)  # the umask decides, as for every other file (27.16)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise ConfigError(key, f"{out_dir} is being written by another it2exp-run (pid {_holder(path)}); "
                              f"wait for it to end or choose another {key}") from None
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        yield
    finally:
        os.close(fd)  # releases the lock; the file stays (unlinking it would race a new writer)


def probe_lock(out_dir: Path, key: str) -> None:
    """Refuse now if another job holds the writer lock of `out_dir` (it is taken for real by
    `execute`; this is checked before Hydra writes the job's .hydra/ into the directory)."""
    if (out_dir / LOCK).exists():
        with writer_lock(out_dir, key):
            pass


NUMBA_CACHE_ENV = "NUMBA_CACHE_DIR"


def check_numba_cache() -> None:
    """NUMBA_CACHE_DIR, when set, takes files, checked before numba is imported: numba would
    otherwise cache elsewhere without a word or, when nowhere is writable, fail as it
    compiles the loop's functions (at import)."""
    if os.environ.get(NUMBA_CACHE_ENV):
        ensure_writable(Path(os.environ[NUMBA_CACHE_ENV]), NUMBA_CACHE_ENV)


def _import_engine():
    """it2exp.experiment's check, check_draws, design and batch_inputs; numba's failure to
    find any writable cache directory for the loop (at import) is one ConfigError."""
    try:
        from .experiment import batch_inputs, check, check_draws, design
    except RuntimeError as exc:
        if "cannot cache function" not in str(exc):
            raise
        raise ConfigError(NUMBA_CACHE_ENV, f"numba finds no writable directory to cache the compiled loop in "
                                           f"({_first_line(exc)}); set {NUMBA_CACHE_ENV} to a writable "
                                           "directory") from None
    return check, check_draws, design, batch_inputs


def check_tabulated(cfg, design, batch_inputs) -> None:
    """ConfigError naming the key whose value, accepted on its own, overflows float64 once
    the engine tabulates it (a NaN or inf table would run on: an 'ok' run of NaN metrics):
    the reference's derivatives a ω^k sin(ω t + φ) up to the plant's relative degree, d(t)'s
    phases ω t and its bound Σ |weight| (not d(t) at each of the 3 n_steps + 1 stage times: a
    Python call each), the delay's ω t, the measurement noise."""
    import numpy as np

    finite = lambda value: bool(np.all(np.isfinite(value)))  # noqa: E731
    d = design(cfg)
    horizon, dist = float(cfg.sim.horizon), cfg.disturbance
    with np.errstate(over="ignore", invalid="ignore"):
        for i, r in enumerate(d.plant.relative_degrees):
            a, w = np.float64(d.reference.amplitude[i]), np.float64(d.reference.omega[i])
            if not (finite(w ** r) and finite(w * horizon)):
                raise ConfigError("reference.omega", f"{w:g} (output {i + 1}) overflows float64 in the reference's "
                                                     f"ω^{r} or ω t over sim.horizon={horizon:g}")
            if not finite(a * w ** r):
                raise ConfigError("reference.amplitude", f"{a:g} (output {i + 1}) overflows float64 in the "
                                                         f"reference's a ω^{r} (omega {w:g})")
        _, _, scenario, settings, _, _, _ = batch_inputs(cfg, d, [0])
        t_end = float(settings.dt) * int(settings.n_steps)  # the last stage time (engine.stage_times)
        # τ(t) = a sin(ω t) (delay.SinusoidalDelay): an ω t beyond float64 is a NaN delay, and the
        # run's NaN state was reported as a divergence at the time ω t overflowed
        w = np.float64(getattr(scenario.delay, "omega", 0.0))
        if not finite(w * t_end):
            raise ConfigError("delay.omega", f"{w:g} overflows float64 in the delay's ω t over sim.horizon={horizon:g}")
        # d_i(t) = Σ_k weight sin(ω t + φ) (experiment.SinusoidSum) is finite at every stage time
        # when ω t is (every seed draws ω < bandwidth, φ < 2π) and Σ_k |weight| is (its bound: seed 0's
        # weights, every seed's for kind sinusoids; a bandlimited seed beyond it diverges in the loop)
        if scenario.disturbance is not None:
            for key, value, ok in (("disturbance.bandwidth", dist.bandwidth, finite(dist.bandwidth * t_end)),
                                   ("disturbance.amplitude", dist.amplitude,
                                    finite(np.abs(scenario.disturbance.weight).sum(-1)))):
                if not ok:
                    raise ConfigError(key, f"{value:g} overflows float64 in d(t) (kind {dist.kind.name}) over "
                                           f"sim.horizon={horizon:g}")
        if scenario.noise is not None and not finite(scenario.noise):
            raise ConfigError("disturbance.noise_std", f"{dist.noise_std:g} overflows float64 in the measurement noise")


def _failing_key(cfg: DictConfig, check) -> str | None:
    """The key whose value alone makes `check` fail with an exception of no key (an
    OverflowError in the design, controller.rho=1e308): the first, in sorted order, of the
    keys set away from the schema's default whose default makes `check` pass; None if none
    does. Run only once `check` failed, so a good config pays nothing."""
    default = flatten(OmegaConf.to_container(OmegaConf.structured(AppConfig)))
    ours = flatten(OmegaConf.to_container(cfg, resolve=True))
    for key in sorted(k for k in ours if k in default and ours[k] != default[k]):
        trial = cfg.copy()
        OmegaConf.update(trial, key, default[key], merge=False)
        try:
            check(trial)
        except Exception:  # noqa: BLE001 - not this key (or not this key alone)
            continue
        return key
    return None


def preflight(cfg: DictConfig, out_dir: Path, key: str = "hydra.run.dir") -> list[int]:
    """Every check before any work; raises ConfigError naming the key. Returns the seeds."""
    from .config import validate

    validate(cfg)
    seeds = cfg.seeds
    seeds = OmegaConf.to_container(seeds) if isinstance(seeds, (ListConfig, DictConfig)) else seeds
    ensure_writable(out_dir, key)  # before the free space of a directory that cannot take a file is measured
    check_numba_cache()
    check, check_draws, design, batch_inputs = _import_engine()  # (check_size's describe imports it too)
    check_size(cfg, seed_count(seeds), out_dir, key)  # before any array (or seed list) is allocated
    def checks(c):  # the tables before the engine's build overflows in them
        check_tabulated(c, design, batch_inputs)
        check(c)

    try:
        checks(cfg)
    except ConfigError:
        raise
    except Exception as exc:  # noqa: BLE001 - a value each check accepts, failing in the design
        raise as_config_error(exc, _failing_key(cfg, checks) or "config") from None
    seeds = seed_list(seeds)
    check_draws(cfg, seeds)
    probe_lock(out_dir, key)
    container = OmegaConf.to_container(cfg, resolve=True)
    if not cfg.overwrite:
        check_existing(out_dir, container, key)
    check_dir(out_dir, container, key, bool(cfg.overwrite))
    return seeds


def _sweep_jobs(config: DictConfig) -> Iterator[tuple[list[str], Path, DictConfig]]:
    """(overrides, output directory, task config) of every job of a basic-sweeper multirun,
    composed as the launcher will compose them (hydra.job.num = the job's index), each
    yielded while HydraConfig holds that job's config (`${hydra:runtime.choices.…}`
    resolves). Hydra 1.3 has no public way to list a sweep's jobs before launching them:
    this repeats what BasicSweeper.sweep and its launchers do."""
    from hydra._internal.core_plugins.basic_sweeper import BasicSweeper
    from hydra.core.global_hydra import GlobalHydra
    from hydra.core.override_parser.overrides_parser import OverridesParser

    loader = GlobalHydra.instance().config_loader()
    params = config.hydra.sweeper.get("params") or {}
    arguments = [f"{k}={v}" for k, v in params.items()] + list(config.hydra.overrides.task)
    overrides = OverridesParser.create(config_loader=loader).parse_overrides(arguments)
    jobs = [list(job) for batch in BasicSweeper.split_arguments(overrides, None) for job in batch]
    hydra_config = HydraConfig.instance()
    launcher_config = hydra_config.cfg
    try:
        for num, job in enumerate(jobs):
            job_cfg = loader.load_sweep_config(config, job)
            with open_dict(job_cfg):
                job_cfg.hydra.job.id = num
                job_cfg.hydra.job.num = num
            hydra_config.set_config(job_cfg)
            path = Path(str(job_cfg.hydra.sweep.dir), str(job_cfg.hydra.sweep.subdir)).absolute()
            yield job, path, _task_config(job_cfg)
    finally:
        hydra_config.cfg = launcher_config


def _sweep_overrides(config: DictConfig) -> list[str]:
    """The sweep's task overrides and sweeper params, less those of keys that change no result."""
    params = config.hydra.sweeper.get("params") or {}
    arguments = [f"{k}={v}" for k, v in params.items()] + list(config.hydra.overrides.task)
    ignored = set(traces.HASH_IGNORED_KEYS)
    return sorted(a for a in arguments if a.split("=", 1)[0].lstrip("+~") not in ignored)


def check_sweep(config: DictConfig, sweep_dir: Path) -> None:
    """Every check of every job of a basic-sweeper multirun (`preflight`), and of the sweep
    directory, before Hydra writes anything into it: two jobs resolving to one directory, a
    job refused (named by its number and overrides), a file the sweep does not write, or a
    multirun.yaml of other overrides (unless overwrite=true) are refused, so that a second
    sweep into a directory never rewrites the provenance of the first."""
    key = "hydra.sweep.dir"
    launcher = config.hydra.get("launcher") or {}
    if str(launcher.get("_target_", "")).endswith("JoblibLauncher"):
        # joblib refuses 0 only once Hydra has written multirun.yaml (`n_jobs == 0 in Parallel
        # has no meaning`, under no key); negative counts are joblib's "all CPUs but |n| - 1"
        n_jobs = launcher.get("n_jobs")
        if n_jobs is not None and (isinstance(n_jobs, bool) or not isinstance(n_jobs, int) or n_jobs == 0):
            raise ConfigError("hydra.launcher.n_jobs", f"must be a non-zero integer (a count of workers, or -1 "
                                                       f"for every CPU), got {n_jobs!r}")
    if not str(config.hydra.sweeper.get("_target_", "")).endswith("BasicSweeper"):
        return  # another sweeper makes its jobs as it goes: each job's own preflight guards them
    seen: dict[Path, list[str]] = {}
    overwrite = False
    for num, (job, path, task) in enumerate(_sweep_jobs(config)):
        if path in seen:
            raise ConfigError("hydra.sweep.subdir", f"the jobs {' '.join(seen[path])!r} and {' '.join(job)!r} "
                              f"both resolve to {path}; make hydra.sweep.subdir tell them apart "
                              "(e.g. add ${hydra.job.num})")
        seen[path] = job
        try:
            preflight(task, path, key)
        except Exception as exc:  # noqa: BLE001 - any failure of a check is bad input (`as_config_error`)
            error = as_config_error(exc)
            raise ConfigError(error.key, f"{error.constraint} (job #{num} [{' '.join(job)}])") from None
        overwrite = overwrite or bool(task.overwrite)
    if not sweep_dir.is_dir():
        return
    tops = {p.relative_to(sweep_dir).parts[0] for p in seen if p != sweep_dir and sweep_dir in p.parents}
    foreign = sorted(set(os.listdir(sweep_dir)) - tops - set(SWEEP_FILES))
    if foreign:
        shown = ", ".join(foreign[:5]) + (f", ... ({len(foreign)})" if len(foreign) > 5 else "")
        raise ConfigError(key, f"{sweep_dir} holds files this sweep does not write ({shown}); choose another {key}")
    stored = sweep_dir / "multirun.yaml"
    if stored.exists() and not overwrite:
        try:
            before = _sweep_overrides(OmegaConf.load(stored))
        except Exception:  # not a multirun.yaml Hydra wrote
            before = None
        if before != _sweep_overrides(config):
            raise ConfigError(key, f"{stored} records a sweep of other overrides ({' '.join(before or ['?'])}); "
                              f"pass overwrite=true to replace it, or choose another {key}")


@contextlib.contextmanager
def _sweep_held(sweep_dir: Path) -> Iterator[None]:
    with writer_lock(sweep_dir, "hydra.sweep.dir"):
        yield


class Preflight(Callback):
    """Hydra callback: check the config and the run directory before Hydra writes anything.

    Registered in conf/config.yaml (hydra.callbacks.preflight). A single run is checked in
    `on_run_start`; a multirun's jobs all in `on_multirun_start` (`check_sweep`), which then
    holds the sweep directory's writer lock until the sweep ends: a second sweep into it is
    refused. Every job checks again in the task function, under its own lock. Nothing may
    escape a callback (Hydra would print it as a warning and run the job): every exception
    becomes the one line and exit code 2.
    """

    def on_run_start(self, config: DictConfig, **kwargs: Any) -> None:
        with _exit_on_config_error():
            preflight(_task_config(config), Path(str(config.hydra.run.dir)).absolute(), "hydra.run.dir")

    def on_multirun_start(self, config: DictConfig, **kwargs: Any) -> None:
        global _NEW_SWEEP_DIRS
        with _exit_on_config_error():
            sweep_dir = Path(str(config.hydra.sweep.dir)).absolute()
            ensure_writable(sweep_dir, "hydra.sweep.dir")
            probe_lock(sweep_dir, "hydra.sweep.dir")  # another sweep writing it: say that first
            check_sweep(config, sweep_dir)
            made, node = [], sweep_dir
            while not node.exists() and node != node.parent:  # the directories this sweep makes
                made.append(node)
                node = node.parent
            # (this process's own record, never a worker's: `_drop_new_sweep_dir`)
            _NEW_SWEEP_DIRS = [sweep_dir] + made if made or not os.listdir(sweep_dir) else []
            sweep_dir.mkdir(parents=True, exist_ok=True)
            self._held = contextlib.ExitStack()
            self._held.enter_context(_sweep_held(sweep_dir))
        # the resource tracker of multiprocessing (which joblib starts, with this process's -W
        # options) would add a "leaked semaphore" warning to the one line of a SIGTERM
        sys.warnoptions.append("ignore:resource_tracker:UserWarning")
        if threading.current_thread() is threading.main_thread():
            # SIGTERM unwinds the sweep like Ctrl-C (`main` prints its one line); the
            # launcher's workers end with this process (`_end_with_parent`). Both signals are
            # recorded too: a launcher may swallow the KeyboardInterrupt (a joblib sweep once
            # exited 0 after SIGINT), and `main` must still not report success.
            for sig in (signal.SIGTERM, signal.SIGINT):
                signal.signal(sig, _record_and_raise)
            sys.unraisablehook = _quiet_when_interrupted(sys.unraisablehook)

    def on_multirun_end(self, config: DictConfig, **kwargs: Any) -> None:
        held = getattr(self, "_held", None)
        if held is not None:
            held.close()

    def __getstate__(self):  # launchers pickle the callbacks into their workers: not the lock
        return {}


# ----- simulation -----------------------------------------------------------------------
def batches(seeds: list[int], batch_size: int) -> list[list[int]]:
    """Consecutive batches of `batch_size` seeds (the last one may be shorter).

    Batches are not split further to feed idle workers: the batched simulator's cost is
    dominated by its per-step overhead up to a few dozen runs, so one batch of 8 runs is
    cheaper than two batches of 4 in two processes.
    """
    return [seeds[i:i + batch_size] for i in range(0, len(seeds), batch_size)]


def simulate_batches(cfg: DictConfig, work: list[list[int]], n_jobs: int,
                     progress=None) -> Iterator[tuple[list[int], list[dict]]]:
    """Yield (batch, results) as batches finish, on min(n_jobs, batches) threads of this
    process (the engine releases the GIL; it compiles or loads each kernel once per process
    under a lock, so no two threads compile it). cfg: the job's typed config;
    progress: called with the runs' worth of steps simulated, as the engine goes (from the
    simulating threads)."""
    from .experiment import run_batch

    workers = min(n_jobs, len(work))
    if workers <= 1:
        for batch in work:
            yield batch, run_batch(cfg, list(batch), progress)
        return
    yield from _threaded_batches(cfg, work, workers, progress)


def _threaded_batches(cfg: DictConfig, work: list[list[int]], workers: int,
                      progress=None) -> Iterator[tuple[list[int], list[dict]]]:
    """The batches on `workers` threads of this process.

    The engine releases the GIL, so threads use the cores as processes would, without a
    process start-up, a second merge of the config into its schema (~0.2 s) or pickling
    the traces back. Only `it2exp.compiled.simulate` runs in the threads; this thread reads the config (OmegaConf is
    not thread-safe) to build each batch's inputs and turns each Result into the batch's
    results. At most 2·workers batches are in flight, so the inputs and traces held stay
    bounded however many seeds the job has.
    """
    from .compiled import simulate
    from .experiment import batch_inputs, batch_results, design

    d = design(cfg)
    pool = cf.ThreadPoolExecutor(max_workers=workers, thread_name_prefix=SIM_THREADS)
    queued, pending = iter(work), {}

    def submit_next():
        batch = next(queued, None)
        if batch is not None:
            pending[pool.submit(simulate, *batch_inputs(cfg, d, batch), progress=progress)] = batch

    try:
        for _ in range(2 * workers):
            submit_next()
        while pending:
            done, _ = cf.wait(pending, return_when=cf.FIRST_COMPLETED)
            for future in done:
                batch = pending.pop(future)
                results = batch_results(batch, future.result())
                submit_next()  # before yielding: the threads keep busy while the caller writes
                yield batch, results
    except BaseException:
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown(wait=True)


def _checked(batch: list[int], results: list[dict]) -> list[dict]:
    got = sorted(int(r["seed"]) for r in results)
    if got != sorted(batch):
        raise RuntimeError(f"run_batch returned seeds {got} for the batch {sorted(batch)}")
    return results


# ----- the job ----------------------------------------------------------------------------
# The sources that compute a run's numbers, relative to the package (a directory: every .py
# below it): the one list of what `code_fingerprint` covers; a plug-in's sources are added
# here. An edit anywhere else (the runner, traces.py, the config checks, the report) cannot
# change a result, so it keeps the runs; config defaults change the config, so its hash.
COMPUTING_SOURCES = ("batched.py", "compiled", "control", "delay.py", "experiment.py", "fuzzy",
                     "hysteresis.py", "metrics.py", "plants", "plugin.py", "sim.py")


def computing_sources(root: Path | None = None) -> list[Path]:
    """The files of COMPUTING_SOURCES that exist, sorted."""
    root = Path(__file__).resolve().parent if root is None else root
    files = []
    for name in COMPUTING_SOURCES:
        path = root / name
        files += sorted(path.rglob("*.py")) if path.is_dir() else [path] if path.is_file() else []
    return sorted(files)


def _code_of(source: str) -> str:
    """A module's code without its comments, docstrings and layout (its syntax tree)."""
    import ast

    tree = ast.parse(source)
    for node in ast.walk(tree):
        body = getattr(node, "body", None)
        if (isinstance(body, list) and body and isinstance(body[0], ast.Expr)
                and isinstance(body[0].value, ast.Constant) and isinstance(body[0].value.value, str)):
            node.body = body[1:] or [ast.Pass()]
    return ast.dump(tree, annotate_fields=False)


def plugin_sources(cfg) -> list[Path]:
    """The modules of the config's plug-ins from outside the package (the user's plant
    class and its bases, the controller class and its law), sorted; "outside" as the
    engine tells a plug-in of the user's from a built-in one (`engine._is_user`: a module
    of another name than it2exp.*, so a user's `it2exp_study` module counts too)."""
    import inspect

    from .compiled.engine import _is_user
    from .experiment import controller_plugin, plant_class

    plugin = controller_plugin(cfg)
    objects = [*plant_class(cfg).__mro__, *type(plugin).__mro__, plugin.law]
    return sorted({Path(inspect.getsourcefile(o)).resolve() for o in objects
                   if o is not None and o.__module__ not in ("builtins", "abc") and _is_user(o)})


def code_fingerprint(cfg=None) -> str:
    """sha256 (16 hex digits) of the code of COMPUTING_SOURCES and, for a config, of its
    plug-ins from outside the package (`plugin_sources`) (comments, docstrings and layout
    left out).

    Stored with every run: a resumed job reuses only runs computed by the same code, so a
    traces file never mixes results of two versions of the simulator; runs of other code
    are set aside (`recover`), not deleted. Each file's code hash is cached beside the
    package's bytecode, keyed by the file's bytes (parsing them all costs ~0.2 s a job).
    """
    import json

    root = Path(__file__).resolve().parent
    cache_path = root / "__pycache__" / f"code-fingerprint.{sys.implementation.cache_tag}.json"
    try:
        cache = json.loads(cache_path.read_text())
    except (OSError, ValueError):
        cache = {}
    fresh, digest = {}, hashlib.sha256()
    for path in computing_sources(root):
        rel, raw = path.relative_to(root).as_posix(), path.read_bytes()
        key = hashlib.sha256(raw).hexdigest()
        stored = cache.get(rel)
        code = stored[1] if isinstance(stored, list) and stored[:1] == [key] else \
            hashlib.sha256(_code_of(raw.decode()).encode()).hexdigest()
        fresh[rel] = [key, code]
        digest.update(f"{rel}\0{code}\0".encode())
    for path in plugin_sources(cfg) if cfg is not None else ():  # the user's, not cached
        digest.update(f"{path.name}\0{hashlib.sha256(_code_of(path.read_text()).encode()).hexdigest()}\0".encode())
    if fresh != cache:
        with contextlib.suppress(OSError):  # a read-only install recomputes each time
            cache_path.parent.mkdir(exist_ok=True)
            _replace_text(cache_path, lambda p: p.write_text(json.dumps(fresh)))
    return digest.hexdigest()[:16]


class JobFailed(CompactHydraException):
    """A multirun job's one-line error (picklable: launchers send it back to the sweep)."""


def job_failed(line: str, hc) -> JobFailed:
    """`line`, naming the job (number, overrides, and the SLURM job id on a cluster), logged
    in the job's own log too: on a SLURM node nothing else records it there."""
    where = f"job #{hc.job.num} [{' '.join(hc.overrides.task)}]"
    if "SLURM_JOB_ID" in os.environ:
        where += f", SLURM job {hc.job.id}"
    error = JobFailed(f"{line} ({where})")
    log.error("%s", error)
    return error


class DiskFull(Exception):
    """The run directory's file system cannot take the next run (or took a failed write)."""

    def __init__(self, out_dir: Path, detail: str):
        super().__init__(f"{out_dir}: {detail}")


def _is_disk_full(exc: BaseException) -> bool:
    # h5py reports a failed write as OSError or RuntimeError with errno 28 in its message
    return getattr(exc, "errno", None) == errno.ENOSPC or "errno = 28" in str(exc) or "No space left" in str(exc)


def free_bytes(path: Path) -> int:
    return shutil.disk_usage(path).free


_FALLOC_FL_KEEP_SIZE = 1  # linux/falloc.h


@functools.lru_cache(maxsize=1)
def _fallocate():
    """libc's fallocate(2) (Linux), or None; os.posix_fallocate cannot keep the file's size."""
    try:
        call = ctypes.CDLL(None, use_errno=True).fallocate
    except (OSError, AttributeError):
        return None
    call.argtypes = [ctypes.c_int, ctypes.c_int, ctypes.c_int64, ctypes.c_int64]
    return call


def reserve(path: Path, nbytes: int) -> bool:
    """Allocate `nbytes` of disk past the end of `path` without changing its size, so that
    HDF5's next writes land in blocks that exist already: a disk filled meanwhile by another
    process cannot fail them (HDF5 does not recover from a failed write, and can crash).
    False where the platform or file system cannot; OSError(ENOSPC) when the disk is full."""
    fallocate = _fallocate()
    if fallocate is None:
        return False
    fd = os.open(path, os.O_WRONLY)
    try:
        if fallocate(fd, _FALLOC_FL_KEEP_SIZE, os.fstat(fd).st_size, nbytes) == 0:
            return True
        err = ctypes.get_errno()
    finally:
        os.close(fd)
    if err == errno.ENOSPC:
        raise OSError(err, os.strerror(err), str(path))
    return False


def release_reserve(path: Path) -> None:
    """Give back the blocks `reserve` allocated past the end of `path` (a truncation to its
    own size frees them)."""
    fd = os.open(path, os.O_WRONLY)
    try:
        os.ftruncate(fd, os.fstat(fd).st_size)
    finally:
        os.close(fd)


def _make_room(out_dir: Path, tmp: Path, room: int) -> None:
    """Reserve room for the next run in `tmp`, or refuse it (DiskFull) before HDF5 writes."""
    try:
        if reserve(tmp, room) or free_bytes(out_dir) >= room:
            return
    except OSError as exc:
        if exc.errno != errno.ENOSPC:
            raise
    raise DiskFull(out_dir, f"no space left for the next run ({_size(room)} needed, "
                            f"{_size(free_bytes(out_dir))} free); free some space and rerun to resume")


def _unlink(*paths: Path) -> None:
    for path in paths:
        with contextlib.suppress(FileNotFoundError):
            path.unlink()


def _set_aside(h5, group, why: str, name: str) -> bool:
    """Copy a run group into the set-aside file as `name` with its reason; False when that
    seed's run of that code is kept there already (the same computation: one copy is kept).
    A damaged run is kept however often its seed was damaged (`.damaged`, `.damaged.2`, ...):
    two damaged copies need not be the same bytes."""
    runs = h5.require_group(traces.RUNS)
    if name in runs and not name.endswith(".damaged"):
        return False
    base, k = name, 1
    while name in runs:
        k += 1
        name = f"{base}.{k}"
    group.file.copy(group, runs, name=name)  # chunks as they are: a damaged run stays as it was
    runs[name].attrs["set_aside_because"] = why
    return True


def recover(out_dir: Path, digest: str, fingerprint: str, use_final: bool = True) -> set[int]:
    """Rebuild `traces.h5.tmp` from the complete runs of a leftover temporary file and of an
    existing `traces.h5` of the same config (not with `use_final` False: overwrite=true), and
    return their seeds (empty: nothing).

    A run is taken when it was computed by this code and verifies (`traces.run_problems`:
    checksums, digest, its seed, status and metrics). Any other complete run, asked for
    or not, is set aside in traces.set-aside.h5 (as ``seed_000007.<fingerprint>``, or
    ``seed_000007.damaged``), never deleted: traces.h5 then holds one code version's
    runs only, and the log says which runs went where."""
    import h5py
    import numpy as np

    final, tmp, fresh = out_dir / TRACES, out_dir / TMP, out_dir / RECOVER
    _unlink(fresh)  # a recovery that was itself interrupted; its sources are intact
    sources = []
    if tmp.exists():
        if traces.is_readable(tmp) and traces.read_traces(tmp, datasets=False)[0].get("config_hash") == digest:
            sources.append(tmp)
        else:
            log.warning("discarding the unreadable leftover %s", tmp)
    if final.exists() and use_final:
        sources.append(final)
    recovered: set[int] = set()
    aside: dict[str, list[int]] = {}  # why -> seeds
    duplicate: dict[str, list[int]] = {}  # why -> seeds whose run of that code is set aside already
    if sources:
        need = sum(p.stat().st_size for p in sources)
        if need > free_bytes(out_dir):
            raise DiskFull(out_dir, f"no space left to recover the {_size(need)} of complete runs "
                                    f"({_size(free_bytes(out_dir))} free); free some space and rerun to resume")
        try:
            with h5py.File(fresh, "w", libver=traces.LIBVER) as dst, contextlib.ExitStack() as stack:
                kept = None
                for src in sources:
                    try:
                        with h5py.File(src, "r") as h5:
                            version, dt = h5.attrs.get("schema_version", 1), float(h5.attrs.get("dt", np.nan))
                            for rid, group in (h5[traces.RUNS].items() if traces.RUNS in h5 else ()):
                                if not group.attrs.get("complete", False):
                                    continue  # a half-written run: it never was a result
                                seed = int(group.attrs.get("seed", -1))
                                code = group.attrs.get("code_fingerprint")
                                found = traces.run_problems(group, dt, digested=version >= 2)
                                if not found and code == fingerprint:
                                    if seed not in recovered:
                                        h5.copy(group, dst.require_group(traces.RUNS), name=rid)
                                        recovered.add(seed)
                                    continue
                                if kept is None:
                                    kept = stack.enter_context(h5py.File(out_dir / SET_ASIDE, "a", libver=traces.LIBVER))
                                    for k, v in h5.attrs.items():
                                        if k not in kept.attrs and k != "seeds":
                                            kept.attrs[k] = v
                                why = "; ".join(found) if found else f"computed by other code ({code})"
                                name = f"{rid}.damaged" if found else f"{rid}.{code}"
                                if _set_aside(kept, group, why, name):
                                    aside.setdefault("damaged" if found else f"other code ({code})", []).append(seed)
                                    if found:
                                        log.warning("a damaged run: %s", why)
                                else:
                                    duplicate.setdefault(f"other code ({code})", []).append(seed)
                    except OSError as exc:
                        if _is_disk_full(exc):
                            raise
                        log.warning("could not recover runs from %s (%s)", src, exc)
                dst.flush()
        except BaseException as exc:
            _unlink(fresh)  # never leave a partial copy behind (full disk, SIGTERM); the sources are untouched
            if isinstance(exc, (OSError, RuntimeError)) and _is_disk_full(exc):
                raise DiskFull(out_dir, "no space left on device while recovering the complete runs; "
                                        "free some space and rerun to resume") from None
            raise
        for why, seeds in aside.items():
            log.warning("set aside %d complete runs (%s; seeds %s) in %s; the requested ones among them are "
                        "simulated again", len(seeds), why, _seed_span(seeds), out_dir / SET_ASIDE)
        for why, seeds in duplicate.items():
            log.warning("dropped %d complete runs (%s; seeds %s) from %s: %s keeps a copy of each already",
                        len(seeds), why, _seed_span(seeds), TRACES, out_dir / SET_ASIDE)
        if recovered:
            log.info("resuming: %d complete runs recovered from %s", len(recovered), ", ".join(p.name for p in sources))
    if recovered:
        os.replace(fresh, tmp)
    else:
        _unlink(fresh, tmp)
    return recovered


def _seed_span(seeds) -> str:
    seeds = sorted(seeds)
    return ", ".join(map(str, seeds[:10])) + (f", ... ({len(seeds)})" if len(seeds) > 10 else "")


def _replace_text(path: Path, write) -> None:
    part = path.with_name(path.name + ".part")
    try:
        write(part)
    except BaseException:
        _unlink(part)
        raise
    os.replace(part, path)


class Interrupted(KeyboardInterrupt):
    """SIGTERM or SIGINT: unwinds the job like Ctrl-C, so the traces file is closed."""

    def __init__(self, signum: int):
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


# the first SIGTERM or SIGINT of the running job (0: none), reset by `_interruptible`: Python
# drops an exception raised inside a callback from C (numba's compiler calls llvmlite's
# object-cache notifier through ctypes) or a finaliser, and the job then stops at its next
# batch (`_stop_if_signalled`) or its next error (`_interruptible`) instead of running on
# to write itself as finished
_JOB_SIGNAL = 0


def _raise_interrupted(signum, frame):
    global _JOB_SIGNAL
    _JOB_SIGNAL = _JOB_SIGNAL or signum
    raise Interrupted(signum)


def _stop_if_signalled() -> None:
    if _JOB_SIGNAL:
        raise Interrupted(_JOB_SIGNAL)


def _quiet_when_interrupted(hook):
    """`sys.unraisablehook` that keeps an Interrupted Python dropped off stderr (the signal is
    recorded and acted on later; the one line stays one line), others to `hook`."""
    def unraisable(info):
        if isinstance(info.exc_value, Interrupted):
            log.info("%s arrived inside a callback; acted on at the next safe point", info.exc_value)
        else:
            hook(info)
    return unraisable


# the first SIGTERM or SIGINT the sweep process received (0: none); read by `main`
_SWEEP_SIGNAL = 0


def _record_and_raise(signum, frame):
    """The sweep process's SIGTERM/SIGINT: record it for `main`, pass it on to the launcher's
    workers as SIGTERM (each job stops as on its own SIGTERM, its complete runs kept), then
    unwind. Python drops an exception raised in a finaliser or a callback from C ("Exception
    ignored ..."), so a Ctrl-C landing there would let the sweep run on and exit 0 (seen in
    loaded full suites); the workers' own signal and the record make it end as interrupted.
    The job's counterpart is `_raise_interrupted`."""
    import multiprocessing

    global _SWEEP_SIGNAL
    if not _SWEEP_SIGNAL:
        _SWEEP_SIGNAL = signum
        for worker in multiprocessing.active_children():  # loky's workers are multiprocessing's
            with contextlib.suppress(ProcessLookupError):
                os.kill(worker.pid, signal.SIGTERM)
    raise Interrupted(signum)


@contextlib.contextmanager
def _interruptible() -> Iterator[None]:
    """SIGTERM raises `Interrupted` in the main thread, as Ctrl-C raises KeyboardInterrupt
    (the default SIGTERM would end the process without closing the traces file). An error
    raised after a signal arrived ends the job as that signal's: its Interrupted was dropped
    where it landed, or replaced while unwinding, and what failed next most likely followed
    from it (numpy's array coercion clears an exception raised in a sequence's `__len__`, then
    reports the config's matrix as not numeric: a job stopped by SIGTERM once said `error:
    plant.gains.K_C: ...`). The error is logged."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    global _JOB_SIGNAL
    _JOB_SIGNAL = 0
    previous = {sig: signal.signal(sig, _raise_interrupted) for sig in (signal.SIGTERM, signal.SIGINT)}
    hook, sys.unraisablehook = sys.unraisablehook, _quiet_when_interrupted(sys.unraisablehook)
    try:
        yield
    except Exception as exc:  # noqa: BLE001 - re-raised unless a signal came first
        if not _JOB_SIGNAL:
            raise
        log.info("after %s: %s: %s (most likely the signal's consequence)", signal.Signals(_JOB_SIGNAL).name,
                 type(exc).__name__, _one_line(str(exc)))
        raise Interrupted(_JOB_SIGNAL) from exc
    finally:
        sys.unraisablehook = hook
        for sig, handler in previous.items():
            signal.signal(sig, handler)


class Progress:
    """Runs simulated, in fractions of a run as the engine reports its steps: a bar on a
    terminal; elsewhere (CI, SLURM) a log line every `interval` seconds with runs done /
    total, rate and ETA, from a timer thread, so a job is seen to be alive while a long
    batch runs. `advance` may be called from any thread."""

    def __init__(self, total: int, desc: str, interval: float = PROGRESS_INTERVAL):
        from tqdm import tqdm

        self.total, self.done, self.start = total, 0.0, time.monotonic()
        self._lock = threading.Lock()
        tty = sys.stderr.isatty()
        self.bar = tqdm(total=total, unit="run", desc=desc, file=sys.stderr, disable=not tty)
        self._stop = threading.Event()
        self._thread = None
        if not tty and total:
            self._thread = threading.Thread(target=self._beat, args=(interval,), name="it2exp-progress", daemon=True)
            self._thread.start()

    def advance(self, runs: float) -> None:
        with self._lock:
            self.done += runs
            self.bar.update(runs)

    def line(self) -> str:
        elapsed = time.monotonic() - self.start
        rate = self.done / elapsed if elapsed > 0 else 0.0
        eta = f"{(self.total - self.done) / rate:.0f} s" if rate > 0 else "unknown"
        return (f"progress: {round(self.done, 1):g}/{self.total} runs, {rate:.3g} runs/s, {elapsed:.0f} s elapsed, "
                f"ETA {eta}")

    def _beat(self, interval: float) -> None:
        while not self._stop.wait(interval):
            log.info(self.line())

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
        self.bar.close()


def execute(cfg: DictConfig, out_dir, key: str = "hydra.run.dir", provenance: dict | None = None) -> Path:
    """Run one job into `out_dir`: check, resume, simulate, write traces.h5 and metrics.csv,
    then `provenance` (.hydra/'s files, `provenance_files`) when given.

    Raises ConfigError (bad input, a directory another job writes), DiskFull, or
    Interrupted (SIGTERM, Ctrl-C; also when one of the others follows a signal) after
    closing the traces file: its complete runs resume."""
    out_dir = Path(out_dir).absolute()
    with _interruptible():
        try:
            seeds = preflight(cfg, out_dir, key)
        except Exception as exc:  # noqa: BLE001 - every failure of a check is bad input (`as_config_error`)
            raise as_config_error(exc) from None
        _stop_if_signalled()  # a signal dropped while checking (a compile's ctypes callback): before any file
        out_dir.mkdir(parents=True, exist_ok=True)
        with writer_lock(out_dir, key):
            container = OmegaConf.to_container(cfg, resolve=True)
            if not cfg.overwrite:  # again under the lock: a job that ended meanwhile may have left traces
                check_existing(out_dir, container, key)
            check_dir(out_dir, container, key, bool(cfg.overwrite))
            warn_identical_runs(cfg, len(seeds))
            final = _execute_locked(cfg, out_dir, seeds)
            if provenance is not None:
                write_provenance(out_dir, provenance)
            return final


def random_sources(cfg) -> list[str]:
    """The keys through which a run's seed changes its result, as
    `it2exp.experiment.draw_scenario` draws them (none: every seed gives the same run)."""
    dist = cfg.disturbance
    found = []
    if any(float(v) > 0 for v in dict(cfg.plant.uncertainty).values()):
        found.append("plant.uncertainty")
    if cfg.plant.x0_noise_std > 0:
        found.append("plant.x0_noise_std")
    if str(dist.kind) != "none" and dist.amplitude > 0:
        found.append("disturbance")
    if dist.noise_std > 0:
        found.append("disturbance.noise_std")
    return found


def warn_identical_runs(cfg, n_runs: int) -> None:
    """Say so when the seeds of a job cannot differ (the README's seeds=8 once did this)."""
    if n_runs > 1 and not random_sources(cfg):
        log.warning("seeds: %d runs with no random source give %d identical runs; turn one on: "
                    "perturbation=small (x(0), or perturbation=replicas), uncertainty=param10 (the plant's "
                    "parameters), noise=small (measurement noise), disturbance=sinusoids or bandlimited "
                    "(d(t), with disturbance.amplitude > 0)", n_runs, n_runs)


def _execute_locked(cfg: DictConfig, out_dir: Path, seeds: list[int]) -> Path:
    import h5py
    import numpy as np

    from .experiment import describe

    container = OmegaConf.to_container(cfg, resolve=True)
    digest = traces.config_hash(container)
    final, tmp = out_dir / TRACES, out_dir / TMP
    fingerprint = code_fingerprint(cfg)

    if cfg.overwrite and tmp.exists() and traces.is_readable(tmp) \
            and traces.read_traces(tmp, datasets=False)[0].get("config_hash") != digest:
        log.info("overwrite=true: discarding %s (an unfinished job of another config)", tmp)
        tmp.unlink()
    # overwrite=true: the old traces.h5 stays until the new one replaces it, at the end

    if (not cfg.overwrite and final.exists() and not tmp.exists()
            and set(seeds) <= set(traces.completed_seeds(final, {"code_fingerprint": fingerprint}))
            and not traces.problems(final)):
        log.info("all %d requested runs are already complete in %s", len(seeds), final)
        done, todo = set(seeds), []
    else:
        done = recover(out_dir, digest, fingerprint, use_final=not cfg.overwrite)
        todo = [s for s in seeds if s not in done]
        meta = describe(cfg)
        # the next run must fit with room to spare: HDF5 cannot recover from a failed write
        room = 2 * run_bytes(cfg, len(meta["state_names"]), len(meta["output_names"]))
        written = 0
        with _dropped_if_empty(tmp, lambda: written or done), h5py.File(tmp, "a", libver=traces.LIBVER) as h5:
            try:
                traces.write_meta(h5, config=OmegaConf.to_yaml(cfg, resolve=True), config_hash=digest,
                                  meta=meta, created_by=f"it2exp-run {_version()}",
                                  code_fingerprint=fingerprint)
                h5.flush()
                work = batches(todo, int(cfg.batch_size))
                if work:
                    workers = min(int(cfg.n_jobs), len(work))
                    log.info("simulating %d runs in %d batches on %s into %s", len(todo), len(work),
                             f"{workers} threads" if workers > 1 else "this process", out_dir)
                progress = Progress(len(todo), str(cfg.name))
                flush_hook = os.environ.get(FLUSH_HOOK)
                try:
                    with contextlib.closing(simulate_batches(cfg, work, int(cfg.n_jobs), progress.advance)) as results_of:
                        for batch, results in results_of:
                            for result in _checked(batch, results):
                                _make_room(out_dir, tmp, room)
                                traces.write_run(h5, result, {"code_fingerprint": fingerprint})
                                written += 1
                            log.info("flushed %d/%d runs (seeds %s)", written, len(todo), _span(batch))
                            if flush_hook:
                                _tell_flushed(flush_hook, written, len(todo))
                            _stop_if_signalled()  # the batch's complete runs are kept
                finally:
                    progress.close()
                _stop_if_signalled()  # never written as finished after a signal
                all_seeds = sorted(int(g.attrs["seed"]) for g in h5[traces.RUNS].values()
                                   if g.attrs.get("complete", False)) if traces.RUNS in h5 else []
                h5.attrs["seeds"] = np.asarray(all_seeds, dtype=np.int64)
            except (OSError, RuntimeError) as exc:
                if not _is_disk_full(exc):
                    raise
                # HDF5 could not write: closing the file would write (and fail) again, and
                # can crash the library. The runs flushed so far are in the file as after a kill.
                _fatal(f"error: {out_dir}: no space left on device after {written} of {len(todo)} runs; "
                       f"the complete runs stay in {tmp.name}: free some space and rerun to resume")
            except Interrupted:
                log.info("interrupted after %d of %d runs", written, len(todo))
                raise
        release_reserve(tmp)  # (after an interruption the resume replaces the file, and frees them)
        os.replace(tmp, final)

    frame = traces.metrics_frame(final)
    try:
        _replace_text(out_dir / METRICS, lambda p: frame.to_csv(p, index=False))
    except OSError as exc:
        if _is_disk_full(exc):
            raise DiskFull(out_dir, f"no space left on device for {METRICS} ({final.name} is complete); "
                                    "free some space and rerun") from None
        raise
    diverged = int((frame["status"] == "diverged").sum()) if len(frame) else 0
    log.info("%s: %d runs (%d diverged; %d simulated now, %d resumed); %s",
             final, len(frame), diverged, len(todo), len(set(seeds) & done), out_dir / METRICS)
    return final


@contextlib.contextmanager
def _dropped_if_empty(tmp: Path, kept) -> Iterator[None]:
    """Remove `tmp` when the job fails holding no run (`kept()` false): a job that failed
    before its first run leaves nothing that a rerun of another config would be refused by."""
    try:
        yield
    except BaseException:
        if not kept():
            _unlink(tmp)
        raise


def _tell_flushed(fifo: str, written: int, total: int) -> None:
    """The test hook (FLUSH_HOOK): after each flushed batch, write "<written> <total>" into
    the named FIFO, then wait for the test to open and close the FIFO `<fifo>.ack`.
    Opening a FIFO blocks until the other end is opened too, so the job stays exactly
    there, mid-run, until the test lets it go on: for a kill, a signal or a second job,
    whatever the machine's load (tests/flush_hook.py)."""
    with open(fifo, "w") as f:
        f.write(f"{written} {total}\n")
    with open(fifo + ".ack") as ack:
        ack.read()


def _tell(line: str, to_stderr: bool = True) -> None:
    """Print `line`, else write it into the job's log file only."""
    if to_stderr:
        print(line, file=sys.stderr, flush=True)
        return
    record = log.makeRecord(log.name, logging.WARNING, __file__, 0, line, None, None)
    for handler in logging.getLogger().handlers:
        if isinstance(handler, logging.FileHandler):
            handler.handle(record)


def _fatal(line: str, code: int = EXIT_FAULT, to_stderr: bool = True) -> None:
    """`_tell` `line` and end the process now, without unwinding (see the disk-full case)."""
    _tell(line, to_stderr)
    logging.shutdown()
    os._exit(code)


def _span(batch: list[int]) -> str:
    return f"{batch[0]}" if len(batch) == 1 else f"{batch[0]}..{batch[-1]}"


def _version() -> str:
    try:
        from importlib.metadata import version

        return version("it2exp")
    except Exception:
        return "unknown"


compose.register_schema()


_PR_SET_PDEATHSIG = 1  # linux/prctl.h


def _end_with_parent() -> None:
    """In a worker process of a launcher (joblib's loky), have the kernel send SIGTERM when
    the sweep process ends, however it ends (kill -9 too): the job then stops as on a
    SIGTERM, its complete runs kept, instead of simulating on as an orphan."""
    import multiprocessing

    parent = multiprocessing.parent_process()
    if parent is None or sys.platform != "linux":
        return  # the sweep's own process (basic launcher), or a job a scheduler started
    libc = ctypes.CDLL(None, use_errno=True)
    if libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0) != 0:
        log.warning("could not ask to end with the sweep (prctl: %s)", os.strerror(ctypes.get_errno()))
    if parent.pid is not None and os.getppid() != parent.pid:  # it ended before the call
        os.kill(os.getpid(), signal.SIGTERM)


def _orphaned() -> bool:
    """A launcher's worker whose sweep process has ended."""
    import multiprocessing

    parent = multiprocessing.parent_process()
    return parent is not None and parent.pid is not None and os.getppid() != parent.pid


def _in_a_job(exc: BaseException) -> bool:
    """Whether `exc` was raised by a job (Hydra's run_job ran it, or a launcher sent it back)
    rather than while Hydra composed the config."""
    if isinstance(exc, JobFailed):
        return True
    tb = exc.__traceback__
    while tb is not None:
        code = tb.tb_frame
        if code.f_globals.get("__name__") == "hydra.core.utils" and code.f_code.co_name in ("run_job", "return_value"):
            return True
        tb = tb.tb_next
    return False


def composition_error(exc: Exception, argv: list[str]) -> ConfigError:
    """The one-line error of a config Hydra could not compose: the option, key or file named."""
    from hydra.errors import MissingConfigException
    from omegaconf.errors import OmegaConfBaseException

    cause = exc.__cause__ if isinstance(exc.__cause__, OmegaConfBaseException) else exc
    if isinstance(exc, MissingConfigException) and exc.missing_cfg_file and "/" in exc.missing_cfg_file:
        group, _, name = exc.missing_cfg_file.rpartition("/")
        options = f"; the options are {', '.join(exc.options)}" if exc.options else ""
        return ConfigError(group, f"no option {name!r} in conf/{group}/{options}")
    if isinstance(cause, OmegaConfBaseException):
        found = as_config_error(cause)
        # OmegaConf names an element of a nested list by its index alone (full_key 0 for
        # plant.theta0.f=[1,2]): the override Hydra was merging names the key then
        merging = re.match(r"Error merging override ([+~]*)([^=\s]+)=", str(exc))
        if merging and not found.key.startswith(merging.group(2)):
            found = ConfigError(merging.group(2), found.constraint)
        return _interpolating_override(cause, argv, found)
    mark = getattr(exc, "problem_mark", None) or getattr(exc, "context_mark", None)
    if mark is not None:  # a YAML syntax error (a tab, an unclosed bracket)
        return ConfigError(str(mark.name), f"is not valid YAML: {_first_line(exc)} (line {mark.line + 1}, "
                                           f"column {mark.column + 1})")
    groups = {p.name for p in Path(conf_dir()).iterdir() if p.is_dir()}
    for arg in argv:
        key, sep, value = arg.lstrip("+~").partition("=")
        if sep and key in groups and value in ("null", "None", ""):
            return ConfigError(key, f"must name an option of conf/{key}/, got {value or 'nothing'!r}")
    return ConfigError("overrides", _one_line(str(exc)))


def _interpolating_override(cause: Exception, argv: list[str], found: ConfigError) -> ConfigError:
    """`found`, or the override that holds the failing interpolation when it is another key's
    (`name=${oc.env:UNSET}` fails while Hydra resolves hydra.run.dir, which reads ${name}):
    the one override whose `${...}` value alone fails with the same kind of error."""
    from omegaconf.errors import OmegaConfBaseException

    culprits = []
    for arg in argv:
        key, sep, value = arg.lstrip("+~").partition("=")
        if sep and "${" in value and key != found.key:
            try:
                OmegaConf.create({"v": value}).v
            except OmegaConfBaseException as exc:
                if type(exc) is type(cause):
                    culprits.append(key)
    if len(culprits) != 1:
        return found
    read_by = f" (read by {found.key})" if found.key not in ("config", "overrides") else ""
    return ConfigError(culprits[0], found.constraint + read_by)


# [the sweep directory, then the directories this process made for it, deepest first] when
# it was new or empty, else []
_NEW_SWEEP_DIRS: list[Path] = []


def _drop_new_sweep_dir() -> None:
    """Undo what a sweep wrote into a new or empty sweep directory when it failed before any
    job (a launcher that refuses its settings once Hydra wrote multirun.yaml): a refusal
    leaves no directory, and no multirun.yaml that would refuse the next sweep. A directory
    that holds anything else (a job) is kept as it is."""
    if not _NEW_SWEEP_DIRS or not _NEW_SWEEP_DIRS[0].is_dir():
        return
    sweep_dir, made = _NEW_SWEEP_DIRS[0], _NEW_SWEEP_DIRS[1:]
    names = set(os.listdir(sweep_dir))
    if not names <= {"multirun.yaml", LOCK}:
        return
    _unlink(*(sweep_dir / n for n in names))
    for directory in made:
        try:
            directory.rmdir()
        except OSError:
            break


def _run_and_report(original, func):
    """Hydra's run_and_report, but a config that cannot be composed (an unknown option, a
    wrong type, an unresolvable interpolation, YAML with a tab, `sim=null`) is one line
    and exit code 2, as our own checks are; a job's failure keeps Hydra's report."""
    try:
        return func()
    except Exception as exc:  # noqa: BLE001 - classified below
        if _SWEEP_SIGNAL:  # told to stop: what the launcher raised since (a worker's end) is that
            raise Interrupted(_SWEEP_SIGNAL) from exc
        if _in_a_job(exc) or os.environ.get("HYDRA_FULL_ERROR") == "1":
            return original(functools.partial(_reraise, exc))
        _drop_new_sweep_dir()
        report_error(composition_error(exc, sys.argv[1:]))
        sys.exit(EXIT_CONFIG_ERROR)


def _reraise(exc: BaseException):
    raise exc


def main() -> None:
    """`it2exp-run [overrides]`: see `it2exp-run --help` (its exit codes too)."""
    import hydra._internal.utils as hydra_utils

    original = hydra_utils.run_and_report
    hydra_utils.run_and_report = functools.partial(_run_and_report, original)
    try:
        _task()
        signum = _SWEEP_SIGNAL  # a signal whose KeyboardInterrupt a launcher swallowed
    except KeyboardInterrupt as exc:  # SIGTERM or Ctrl-C of a sweep (a job prints its own line)
        signum = getattr(exc, "signum", signal.SIGINT)
    except SystemExit:  # a worker's exit sent back by the launcher, once the sweep was told to stop
        if not _SWEEP_SIGNAL:
            raise
        signum = _SWEEP_SIGNAL
    finally:
        hydra_utils.run_and_report = original
    if signum:
        print(f"interrupted ({signal.Signals(signum).name}): each job's complete runs are kept in its "
              f"{TMP}; rerun the same command to resume", file=sys.stderr, flush=True)
        sys.exit(128 + signum)


@hydra.main(version_base="1.3", config_path=conf_dir(), config_name="config")
def _task(cfg: DictConfig) -> None:
    """One job: `execute` into Hydra's output directory, each outcome one line and its exit code."""
    _end_with_parent()
    hc = HydraConfig.get()
    single = hc.mode == RunMode.RUN
    key = "hydra.run.dir" if single else "hydra.sweep.dir"
    out_dir = Path(hc.runtime.output_dir).absolute()
    try:
        execute(cfg, out_dir, key, provenance_files(cfg, hc))
    except ConfigError as exc:
        if single:
            report_error(exc)
            sys.exit(EXIT_CONFIG_ERROR)
        # a multirun job: the launcher records the failure, and the sweep prints it after
        # the job's overrides as this one line (a compact Hydra error has no traceback)
        raise job_failed(f"error: {exc.key}: {_one_line(exc.constraint)}", hc) from None
    except DiskFull as exc:
        if single:
            print(f"error: {exc}", file=sys.stderr, flush=True)
            sys.exit(EXIT_FAULT)
        raise job_failed(f"error: {exc}", hc) from None
    except KeyboardInterrupt as exc:
        signum = getattr(exc, "signum", signal.SIGINT)
        kept = out_dir / TMP
        where = f"the complete runs are kept in {kept}; rerun the same command to resume" if kept.exists() else \
            "no run was kept"
        line = f"interrupted ({signal.Signals(signum).name}): {where}"
        # A launcher's worker (its sweep ended, kill -9 or TERM; Ctrl-C of the group) writes
        # its line into the job's log only: the sweep's own line speaks for its jobs, or,
        # killed, nothing can; a line from every worker would follow it.
        import multiprocessing

        said = multiprocessing.parent_process() is None
        if _orphaned() or any(t.is_alive() and t.name.startswith(SIM_THREADS) for t in threading.enumerate()):
            # the interpreter's exit would wait for the threads still simulating; an orphaned
            # worker would wait for its dead sweep to take the job's result
            _fatal(line, 128 + signum, to_stderr=said)
        _tell(line, to_stderr=said)
        sys.exit(128 + signum)


if __name__ == "__main__":
    main()
