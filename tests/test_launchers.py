"""Multiruns with Hydra's joblib and submitit_local launchers: one traces.h5 per job, each
with the config of its own overrides."""
from __future__ import annotations

import multiprocessing
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml
from omegaconf import OmegaConf

from it2exp import runner, traces

from conftest import CLI

SWEEP = ["approximator=type1,it2", "sim.horizon=0.5", "seeds=2", "n_jobs=1"]


def _check_jobs(sweep_dir, n_jobs: int = 2) -> None:
    jobs = sorted(p for p in sweep_dir.iterdir() if p.is_dir() and p.name.isdigit())
    assert [p.name for p in jobs] == [str(i) for i in range(n_jobs)]
    kinds, hashes = set(), set()
    for job in jobs:
        overrides = yaml.safe_load((job / ".hydra" / "overrides.yaml").read_text())
        wanted = dict(o.split("=", 1) for o in overrides)["approximator"]
        meta, runs = traces.read_traces(job / "traces.h5", datasets=["t"])
        cfg = OmegaConf.create(meta["config"])
        assert cfg.approximator.kind == wanted and cfg.sim.horizon == 0.5
        assert list(runs) == ["seed_000000", "seed_000001"]
        assert len(runs["seed_000000"]["datasets"]["t"]) == 51
        assert (job / "metrics.csv").is_file()
        assert not list(job.glob("traces.h5.tmp*"))
        kinds.add(cfg.approximator.kind)
        hashes.add(meta["config_hash"])
    assert kinds == {"type1", "it2"} and len(hashes) == 2


@pytest.mark.slow
def test_joblib_launcher(cli, tmp_path):
    sweep = tmp_path / "joblib"
    proc = cli("-m", "hydra/launcher=joblib", "hydra.launcher.n_jobs=2", *SWEEP, f"hydra.sweep.dir={sweep}")
    assert proc.returncode == 0, proc.stderr
    _check_jobs(sweep)


@pytest.mark.slow
def test_submitit_local_launcher(cli, tmp_path):
    sweep = tmp_path / "submitit"
    proc = cli("-m", "hydra/launcher=submitit_local", "hydra.launcher.timeout_min=10", *SWEEP,
               f"hydra.sweep.dir={sweep}")
    assert proc.returncode == 0, proc.stderr
    _check_jobs(sweep)


@pytest.mark.slow
def test_basic_launcher_with_fixed_cell_dirs(cli, tmp_path):
    """The layout `make reproduce` relies on: a fixed directory per cell, resumable."""
    sweep = tmp_path / "reproduce"
    args = ["-m", "experiment=case3", "approximator=it2", "controller=iait2f,baseline", "seeds=1",
            "sim.horizon=0.5", "n_jobs=1", f"hydra.sweep.dir={sweep}",
            "hydra.sweep.subdir=${name}/${approximator.kind}-${controller.kind}"]
    proc = cli(*args)
    assert proc.returncode == 0, proc.stderr
    cells = sorted(str(p.parent.relative_to(sweep)) for p in sweep.rglob("traces.h5"))
    assert cells == ["case3/it2-baseline", "case3/it2-iait2f"]
    for cell in cells:
        cfg = OmegaConf.create(traces.read_traces(sweep / cell / "traces.h5", datasets=False)[0]["config"])
        assert f"{cfg.name}/{cfg.approximator.kind}-{cfg.controller.kind}" == cell
    again = cli(*args)
    assert again.returncode == 0, again.stderr
    assert again.stdout.count("already complete") == 2


def _descendants(pid: int) -> list[int]:
    found = []
    for task in Path(f"/proc/{pid}/task").glob("*"):
        for child in (task / "children").read_text().split():
            found += [int(child), *_descendants(int(child))]
    return found


def _wait(condition, bound: float = 600.0) -> None:
    """Until `condition()` holds; `bound` only ends a test whose event never comes (the
    assertion after it fails), it is not a duration the test expects."""
    deadline = time.monotonic() + bound
    while not condition() and time.monotonic() < deadline:
        time.sleep(0.05)


def _alive(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] not in ("Z", "X")
    except FileNotFoundError:
        return False


def test_a_signal_whose_interrupt_a_launcher_swallowed_still_ends_the_sweep_as_interrupted(monkeypatch, capsys):
    """A real SIGINT to the sweep process, delivered while a launcher's code catches the
    KeyboardInterrupt (as Python drops one raised in a finaliser; a joblib sweep once exited
    0 after SIGINT under a loaded suite): `main` still exits 130 with the sweep's one line, as
    an unswallowed Ctrl-C does, and the launcher's worker (here a sleeping multiprocessing
    child) is sent SIGTERM, so its job stops too. The handler is the one
    `Preflight.on_multirun_start` installs."""
    worker = multiprocessing.get_context("spawn").Process(target=time.sleep, args=(600,))
    worker.start()
    monkeypatch.setattr(multiprocessing, "active_children", lambda: [worker])

    def launcher_that_swallows():
        previous = signal.signal(signal.SIGINT, runner._record_and_raise)
        try:
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(5)  # the handler runs here, in the main thread
        except KeyboardInterrupt:
            pass
        finally:
            signal.signal(signal.SIGINT, previous)

    monkeypatch.setattr(runner, "_task", launcher_that_swallows)
    monkeypatch.setattr(runner, "_SWEEP_SIGNAL", 0)
    with pytest.raises(SystemExit) as ended:
        runner.main()
    assert ended.value.code == 128 + signal.SIGINT
    assert capsys.readouterr().err.splitlines() == [
        "interrupted (SIGINT): each job's complete runs are kept in its traces.h5.tmp; rerun the same command to resume"]
    worker.join(60)
    if worker.is_alive():
        worker.kill()
    assert worker.exitcode == -signal.SIGTERM


class _SignallingRows:
    """A nested list as numpy sees OmegaConf's ListConfig (a sequence: `__len__`, `__getitem__`),
    whose `__len__` sends this process SIGTERM: the handler's Interrupted is raised inside numpy's
    array coercion, which clears it and reports the rows as not numeric (numpy 2.4)."""

    def __init__(self, rows):
        self.rows = rows

    def __len__(self):
        os.kill(os.getpid(), signal.SIGTERM)
        return len(self.rows)

    def __getitem__(self, i):
        return self.rows[i]


def _refused_by_numpy():
    """parts.matrix of rows whose `__len__` signals: numpy drops the Interrupted, matrix refuses."""
    from it2exp.control.parts import matrix

    matrix("plant.gains.K_C", _SignallingRows([[1.0, 2.0]]), (1, 2))


def _refused_after_a_swallowed_signal():
    """The same without numpy: the Interrupted caught and dropped, then a ConfigError."""
    from it2exp.config import ConfigError

    try:
        os.kill(os.getpid(), signal.SIGTERM)
    except runner.Interrupted:
        pass
    raise ConfigError("plant.gains.K_C", "must be a numeric matrix of shape (1, 2)")


def _passed_after_a_swallowed_signal():
    """The Interrupted caught and dropped, and nothing fails after it."""
    try:
        os.kill(os.getpid(), signal.SIGTERM)
    except runner.Interrupted:
        pass


@pytest.mark.parametrize("refused, contexts", [
    (_refused_by_numpy, ("_interruptible", "_exit_on_config_error")),
    (_refused_after_a_swallowed_signal, ("_interruptible", "_exit_on_config_error")),
    (_passed_after_a_swallowed_signal, ("_exit_on_config_error",))])  # a job's own stops at its next batch
def test_an_error_after_a_dropped_signal_stops_the_job_as_interrupted(refused, contexts, monkeypatch):
    """SIGTERM whose Interrupted is dropped, then a ConfigError (seen in a full suite: a joblib job whose
    sweep took kill -9 logged `error: plant.gains.K_C: must be a numeric matrix of shape (4, 2)`
    instead of its interrupted line, the signal having landed in numpy's coercion of the matrix): the
    job's context and the callbacks' (`_exit_on_config_error`) end as Interrupted(SIGTERM), the error
    its cause, and restore the handlers; the callbacks' checks end so when nothing failed, too. Without
    a signal the error stays itself."""
    from it2exp.config import ConfigError

    monkeypatch.setattr(runner, "_JOB_SIGNAL", 0)
    hook = sys.unraisablehook

    def ignored(signum, frame):  # what a context that installs no handler leaves: a failure, not an exit
        pass
    outside = signal.signal(signal.SIGTERM, ignored)
    try:
        for context in contexts:
            with pytest.raises(runner.Interrupted) as ended:
                with getattr(runner, context)():
                    refused()
            assert ended.value.signum == signal.SIGTERM
            if refused is _refused_after_a_swallowed_signal:  # (numpy may one day pass the Interrupted on)
                assert isinstance(ended.value.__cause__, ConfigError)
            assert signal.getsignal(signal.SIGTERM) is ignored and sys.unraisablehook is hook  # restored
    finally:
        signal.signal(signal.SIGTERM, outside)
    with pytest.raises(ConfigError, match="plant.gains.K_C"):
        with runner._interruptible():
            raise ConfigError("plant.gains.K_C", "must be finite")


DROPS_THE_INTERRUPT = """
import sys
import it2exp.runner as runner
handler = runner._record_and_raise
def dropped(signum, frame):
    try:
        handler(signum, frame)
    except KeyboardInterrupt:
        pass  # as Python drops an exception raised while a finaliser runs
runner._record_and_raise = dropped
sys.argv = ["it2exp-run", *sys.argv[1:]]
runner.main()
"""


JOB_DROPS_THE_INTERRUPT = DROPS_THE_INTERRUPT.replace("_record_and_raise", "_raise_interrupted")


@pytest.mark.slow
def test_a_job_whose_interrupt_is_dropped_stops_at_its_next_batch(cli_env, tmp_path):
    """`it2exp-run seeds=4 batch_size=1 sim.horizon=2000`, SIGTERM once it simulates, the
    handler's Interrupted dropped as Python drops one raised in a ctypes callback (seen in a
    cold suite: numba's compiler calling llvmlite's object-cache notifier, "Exception ignored
    on calling ctypes callback function"): exit 143, the one line on stderr and nothing else,
    the job never written as finished, its complete runs kept in traces.h5.tmp."""
    out = tmp_path / "run"
    args = ["sim.horizon=2000", "sim.record_every=100", "seeds=4", "batch_size=1", "n_jobs=1", f"hydra.run.dir={out}"]
    proc = subprocess.Popen([str(CLI.parent / "python"), "-c", JOB_DROPS_THE_INTERRUPT, *args], env=cli_env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        log = out / "it2exp-run.log"
        _wait(lambda: (log.exists() and "simulating" in log.read_text()) or proc.poll() is not None)
        assert proc.poll() is None, proc.stderr.read()
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=300)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 128 + signal.SIGTERM, err
    assert [line for line in err.splitlines() if not line.startswith("seeds:")] == [
        f"interrupted (SIGTERM): the complete runs are kept in {out / 'traces.h5.tmp'}; rerun the same command to resume"]
    assert re.search(r"interrupted after \d+ of 4 runs", log.read_text()), log.read_text()
    assert not (out / "traces.h5").exists() and (out / "traces.h5.tmp").exists()


@pytest.mark.slow
def test_a_joblib_sweep_whose_interrupt_is_dropped_still_stops_as_interrupted(cli_env, tmp_path):
    """The joblib sweep of the test below, its SIGINT landing where Python drops the
    KeyboardInterrupt (what let a sweep run on to exit 0, with its jobs written as finished,
    under a loaded suite; here forced by wrapping the sweep's handler): exit 130 and the
    sweep's one line, every worker ended, no job written as finished."""
    sweep = tmp_path / "sw"
    args = ["-m", "hydra/launcher=joblib", "hydra.launcher.n_jobs=2", "approximator=it2,type1",
            "sim.horizon=2000", "sim.record_every=100", "seeds=4", "batch_size=1", "n_jobs=1",
            f"hydra.sweep.dir={sweep}"]
    proc = subprocess.Popen([str(CLI.parent / "python"), "-c", DROPS_THE_INTERRUPT, *args], env=cli_env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        logs = [sweep / "0" / "it2exp-run.log", sweep / "1" / "it2exp-run.log"]
        _wait(lambda: all(p.exists() and "simulating" in p.read_text() for p in logs) or proc.poll() is not None)
        assert proc.poll() is None, proc.stderr.read()
        workers = _descendants(proc.pid)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    _wait(lambda: not any(_alive(pid) for pid in workers))
    assert proc.returncode == 128 + signal.SIGINT, err
    assert err.strip().splitlines()[-1] == ("interrupted (SIGINT): each job's complete runs are kept in its "
                                            "traces.h5.tmp; rerun the same command to resume"), err
    assert not list(sweep.rglob("traces.h5"))


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM, signal.SIGINT, signal.SIGHUP],
                         ids=["kill-9", "TERM", "INT", "HUP"])  # INT (kill -INT), HUP (a closed terminal): not in the issue
def test_joblib_workers_end_with_the_sweep(cli_env, tmp_path, sig):
    """`it2exp-run -m hydra/launcher=joblib hydra.launcher.n_jobs=2 approximator=it2,type1
    sim.horizon=2000 ...`, then kill -9 (or TERM) of the sweep process once both jobs
    simulate: every process it started (the loky workers, joblib's resource trackers) ends,
    none keeps simulating as an orphan of PID 1. TERM: exit 143 and the sweep's one line;
    kill -9: no line on stderr (a worker is sent SIGTERM when its parent dies,
    PR_SET_PDEATHSIG, and writes its line into its job's log only). On disk: each job's
    traces.h5.tmp, for the same command to resume."""
    sweep = tmp_path / "sw"
    args = ["-m", "hydra/launcher=joblib", "hydra.launcher.n_jobs=2", "approximator=it2,type1",
            "sim.horizon=2000", "sim.record_every=100", "seeds=4", "batch_size=1", "n_jobs=1",
            f"hydra.sweep.dir={sweep}"]
    proc = subprocess.Popen([str(CLI), *args], env=cli_env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True, start_new_session=True)
    try:
        logs = [sweep / "0" / "it2exp-run.log", sweep / "1" / "it2exp-run.log"]
        _wait(lambda: all(p.exists() and "simulating" in p.read_text() for p in logs)  # both jobs in their loop
              or proc.poll() is not None)
        assert proc.poll() is None, proc.stderr.read()
        workers = _descendants(proc.pid)
        assert workers, "the joblib launcher started no process"
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    _wait(lambda: not any(_alive(pid) for pid in workers))  # the kernel's signal, then each job's unwinding
    assert [pid for pid in workers if _alive(pid)] == []
    lines = err.strip().splitlines()
    if sig in (signal.SIGTERM, signal.SIGINT):
        assert proc.returncode == 128 + sig
        assert lines == [f"interrupted ({sig.name}): each job's complete runs are kept in its traces.h5.tmp; "
                         "rerun the same command to resume"]
    else:  # the sweep ends at once (SIGHUP's default action, as kill -9's)
        assert proc.returncode == -sig
        assert lines == [], err
        for job_log in logs:  # each job says where its runs are, in its own log
            # the handler's line, or (the signal inside a batch, before the handler's turn; seen once
            # under load, 2026-12-24) the run loop's own "interrupted after k of n runs"
            assert re.search(r"interrupted (\(SIGTERM\): |after \d+ of \d+ runs)", job_log.read_text()), \
                job_log.read_text()
    assert not list(sweep.rglob("traces.h5"))  # no job finished: they ended with the sweep
