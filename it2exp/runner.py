"""`it2exp-run`: the Hydra entry point. Compose a config, check it, simulate its seeds, write traces.

Flow of one job (`execute`):

1. `preflight`: `it2exp.experiment.check(cfg)` (every check that needs no simulation),
   the output directory is writable, and no `traces.h5` / `traces.h5.tmp` of a
   *different* config is in it (refused unless `overwrite=true`). A `ConfigError`
   prints one line, ``error: <key>: <constraint>``, and exits with code 2. For a single
   run this happens in the `Preflight` callback, before Hydra creates the directory.
2. Resume: the complete runs of a leftover `traces.h5.tmp` (an interrupted writer) and of
   an existing `traces.h5` (same config, e.g. fewer seeds) are copied into a fresh
   `traces.h5.tmp`; a half-written run group (no ``complete`` attribute) is dropped, and
   so is a run computed by other code (its ``code_fingerprint`` differs).
3. The remaining seeds are cut into batches of `batch_size`, simulated by
   `experiment.run_batch` on min(`n_jobs`, number of batches) workers (in this process
   when that is 1): threads (the engine releases the GIL), after the engine is compiled
   or loaded once in this process. This process is the only HDF5 writer and flushes
   every run as it arrives.
4. `traces.h5.tmp` is renamed to `traces.h5`; `metrics.csv` (one row per run) is written.

No module-level mutable state: joblib's launcher reuses worker processes between jobs.
"""
from __future__ import annotations

import concurrent.futures as cf
import contextlib
import hashlib
import logging
import os
import sys
import tempfile
from pathlib import Path
from typing import Any, Iterator

import hydra
from hydra.core.hydra_config import HydraConfig
from hydra.errors import CompactHydraException
from hydra.experimental.callback import Callback
from hydra.types import RunMode
from omegaconf import DictConfig, ListConfig, OmegaConf

from . import traces
from . import compose
from .config import AppConfig, ConfigError, flatten, seed_list

log = logging.getLogger(__name__)

TRACES = "traces.h5"
TMP = "traces.h5.tmp"
RECOVER = "traces.h5.tmp.new"  # a fresh temporary file being filled from leftovers
METRICS = "metrics.csv"
EXIT_CONFIG_ERROR = 2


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


class JobConfigError(CompactHydraException):
    """A multirun job's ConfigError, as the sweep reports it: Hydra prints a
    CompactHydraException as its message alone, one line, where a ConfigError raised in
    a job run elsewhere (a SLURM node) would reach the sweep as a traceback."""


def job_error(exc: ConfigError, hc) -> JobConfigError:
    """`error: <key>: <constraint>`, naming the job (number, overrides, SLURM job id)."""
    where = f"job #{hc.job.num} [{' '.join(hc.overrides.task)}]"
    if "SLURM_JOB_ID" in os.environ:
        where += f", SLURM job {hc.job.id}"
    return JobConfigError(f"error: {exc.key}: {_one_line(exc.constraint)} ({where})")


@contextlib.contextmanager
def _exit_on_config_error():
    try:
        yield
    except ConfigError as exc:
        report_error(exc)
        sys.exit(EXIT_CONFIG_ERROR)


# ----- preflight ------------------------------------------------------------------------
def ensure_writable(path: Path, key: str) -> None:
    """Create `path` if needed and prove that a file can be written in it (works for root)."""
    try:
        path.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".write-probe-", dir=path)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise ConfigError(key, f"must be a writable directory; {path}: {exc.strerror or exc}") from None


def _differing_keys(stored_yaml: str, container: dict, limit: int = 6) -> str:
    try:
        stored = OmegaConf.to_container(OmegaConf.create(stored_yaml), resolve=True)
    except Exception:  # an unparsable stored config: nothing to compare
        return ""
    ignored = set(traces.HASH_IGNORED_KEYS)
    a = {k: v for k, v in flatten({k: v for k, v in stored.items() if k not in ignored}, traces._normalise).items()}
    b = {k: v for k, v in flatten({k: v for k, v in container.items() if k not in ignored}, traces._normalise).items()}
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


def preflight(cfg: DictConfig, out_dir: Path, key: str = "hydra.run.dir") -> list[int]:
    """Every check before any work; raises ConfigError naming the key. Returns the seeds."""
    from .experiment import check

    check(cfg)
    seeds = cfg.seeds
    seeds = seed_list(OmegaConf.to_container(seeds) if isinstance(seeds, ListConfig) else seeds)
    ensure_writable(out_dir, key)
    if not cfg.overwrite:
        check_existing(out_dir, OmegaConf.to_container(cfg, resolve=True), key)
    return seeds


class Preflight(Callback):
    """Hydra callback: check the config and the run directory before Hydra creates it.

    Registered in conf/config.yaml (hydra.callbacks.preflight). Multirun jobs are checked
    in the task function (their configs only exist there).
    """

    def on_run_start(self, config: DictConfig, **kwargs: Any) -> None:
        try:
            out_dir = Path(str(config.hydra.run.dir)).absolute()
        except Exception:  # an interpolation only the job can resolve: checked in the job
            return
        with _exit_on_config_error():
            preflight(_task_config(config), out_dir, "hydra.run.dir")

    def on_multirun_start(self, config: DictConfig, **kwargs: Any) -> None:
        try:
            sweep_dir = Path(str(config.hydra.sweep.dir)).absolute()
        except Exception:
            return
        with _exit_on_config_error():
            ensure_writable(sweep_dir, "hydra.sweep.dir")


# ----- simulation -----------------------------------------------------------------------
def batches(seeds: list[int], batch_size: int) -> list[list[int]]:
    """Consecutive batches of `batch_size` seeds (the last one may be shorter).

    Batches are not split further to feed idle workers: the batched simulator's cost is
    dominated by its per-step overhead up to a few dozen runs, so one batch of 8 runs is
    cheaper than two batches of 4 in two processes.
    """
    return [seeds[i:i + batch_size] for i in range(0, len(seeds), batch_size)]


def simulate_batches(cfg: DictConfig, work: list[list[int]], n_jobs: int) -> Iterator[tuple[list[int], list[dict]]]:
    """Yield (batch, results) as batches finish, on min(n_jobs, batches) threads of this
    process (the engine releases the GIL), after the engine has been compiled or loaded
    here once (`warm_up`), so that no two threads compile it. cfg: the job's typed config."""
    from .compiled import warm_up
    from .experiment import run_batch

    warm_up()
    workers = min(n_jobs, len(work))
    if workers <= 1:
        for batch in work:
            yield batch, run_batch(cfg, list(batch))
        return
    yield from _threaded_batches(cfg, work, workers)


def _threaded_batches(cfg: DictConfig, work: list[list[int]], workers: int) -> Iterator[tuple[list[int], list[dict]]]:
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
    pool = cf.ThreadPoolExecutor(max_workers=workers, thread_name_prefix="it2exp-sim")
    queued, pending = iter(work), {}

    def submit_next():
        batch = next(queued, None)
        if batch is not None:
            pending[pool.submit(simulate, *batch_inputs(cfg, d, batch))] = batch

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
def code_fingerprint() -> str:
    """sha256 (16 hex digits) of the package's Python sources except it2exp/report/.

    Stored with every run: a resumed job reuses only runs computed by the same code, so a
    traces file never mixes results of two versions of the simulator.
    """
    root = Path(__file__).resolve().parent
    digest = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        rel = path.relative_to(root)
        if rel.parts[0] == "report":
            continue
        digest.update(rel.as_posix().encode() + b"\0" + path.read_bytes() + b"\0")
    return digest.hexdigest()[:16]


def recover(out_dir: Path, digest: str, fingerprint: str) -> set[int]:
    """Rebuild `traces.h5.tmp` from the complete runs of a leftover temporary file and of an
    existing `traces.h5` of the same config and code; returns their seeds (empty: nothing)."""
    final, tmp, fresh = out_dir / TRACES, out_dir / TMP, out_dir / RECOVER
    if fresh.exists():
        fresh.unlink()  # a recovery that was itself interrupted; its sources are intact
    sources = []
    if tmp.exists():
        if traces.is_readable(tmp) and traces.read_traces(tmp, datasets=False)[0].get("config_hash") == digest:
            sources.append(tmp)
        else:
            log.warning("discarding the unreadable leftover %s", tmp)
    if final.exists():
        sources.append(final)
    recovered: set[int] = set()
    if sources:
        import h5py

        same_code = {"code_fingerprint": fingerprint}
        with h5py.File(fresh, "w") as dst:
            for src in sources:
                try:
                    stale = set(traces.completed_seeds(src)) - set(traces.completed_seeds(src, same_code)) - recovered
                    recovered |= set(traces.copy_complete_runs(src, dst, skip=recovered, match=same_code))
                except OSError as exc:
                    log.warning("could not recover runs from %s (%s)", src, exc)
                    continue
                if stale - recovered:
                    log.warning("%d runs in %s were computed by other code (not %s); recomputing them",
                                len(stale - recovered), src, fingerprint)
        if recovered:
            log.info("resuming: %d complete runs recovered from %s", len(recovered), ", ".join(p.name for p in sources))
    if recovered:
        os.replace(fresh, tmp)
    else:
        for path in (fresh, tmp):
            if path.exists():
                path.unlink()
    return recovered


def _replace_text(path: Path, write) -> None:
    part = path.with_name(path.name + ".part")
    write(part)
    os.replace(part, path)


def execute(cfg: DictConfig, out_dir, key: str = "hydra.run.dir") -> Path:
    """Run one job into `out_dir`: check, resume, simulate, write traces.h5 and metrics.csv."""
    import h5py
    import numpy as np
    from tqdm import tqdm

    from .experiment import describe

    out_dir = Path(out_dir).absolute()
    seeds = preflight(cfg, out_dir, key)
    container = OmegaConf.to_container(cfg, resolve=True)
    digest = traces.config_hash(container)
    final, tmp = out_dir / TRACES, out_dir / TMP
    fingerprint = code_fingerprint()

    if cfg.overwrite:
        for path in (final, tmp, out_dir / RECOVER):
            if path.exists():
                log.info("overwrite=true: removing %s", path)
                path.unlink()

    if (final.exists() and not tmp.exists()
            and set(seeds) <= set(traces.completed_seeds(final, {"code_fingerprint": fingerprint}))):
        log.info("all %d requested runs are already complete in %s", len(seeds), final)
        done, todo = set(seeds), []
    else:
        done = recover(out_dir, digest, fingerprint)
        todo = [s for s in seeds if s not in done]
        with h5py.File(tmp, "a") as h5:
            traces.write_meta(h5, config=OmegaConf.to_yaml(cfg, resolve=True), config_hash=digest,
                              meta=describe(cfg), created_by=f"it2exp-run {_version()}",
                              code_fingerprint=fingerprint)
            h5.flush()
            work = batches(todo, int(cfg.batch_size))
            if work:
                workers = min(int(cfg.n_jobs), len(work))
                log.info("simulating %d runs in %d batches on %s into %s", len(todo), len(work),
                         f"{workers} threads" if workers > 1 else "this process", out_dir)
            bar = tqdm(total=len(todo), unit="run", desc=str(cfg.name), file=sys.stderr,
                       disable=not sys.stderr.isatty())
            written = 0
            try:
                for batch, results in simulate_batches(cfg, work, int(cfg.n_jobs)):
                    for result in _checked(batch, results):
                        traces.write_run(h5, result, {"code_fingerprint": fingerprint})
                    written += len(results)
                    bar.update(len(results))
                    log.info("flushed %d/%d runs (seeds %s)", written, len(todo), _span(batch))
            finally:
                bar.close()
            all_seeds = sorted(int(g.attrs["seed"]) for g in h5[traces.RUNS].values()
                               if g.attrs.get("complete", False)) if traces.RUNS in h5 else []
            h5.attrs["seeds"] = np.asarray(all_seeds, dtype=np.int64)
        os.replace(tmp, final)

    frame = traces.metrics_frame(final)
    _replace_text(out_dir / METRICS, lambda p: frame.to_csv(p, index=False))
    diverged = int((frame["status"] == "diverged").sum()) if len(frame) else 0
    log.info("%s: %d runs (%d diverged; %d simulated now, %d resumed); %s",
             final, len(frame), diverged, len(todo), len(set(seeds) & done), out_dir / METRICS)
    return final


def _span(batch: list[int]) -> str:
    return f"{batch[0]}" if len(batch) == 1 else f"{batch[0]}..{batch[-1]}"


def _version() -> str:
    try:
        from importlib.metadata import version

        return version("it2exp")
    except Exception:
        return "unknown"


compose.register_schema()


@hydra.main(version_base="1.3", config_path=conf_dir(), config_name="config")
def main(cfg: DictConfig) -> None:
    """`it2exp-run [overrides]`: see `it2exp-run --help`."""
    hc = HydraConfig.get()
    single = hc.mode == RunMode.RUN
    key = "hydra.run.dir" if single else "hydra.sweep.dir"
    try:
        execute(cfg, Path(hc.runtime.output_dir), key)
    except ConfigError as exc:
        if single:
            report_error(exc)
            sys.exit(EXIT_CONFIG_ERROR)
        error = job_error(exc, hc)
        log.error("%s", error)  # the job's own log: on a SLURM node nothing else records it there
        raise error from None  # the launcher returns it to the sweep, which prints it


if __name__ == "__main__":
    main()
