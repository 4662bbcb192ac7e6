"""Faults (issue 19): two writers, killed or interrupted jobs, a full disk, silent corruption.

For each: the command, its exit code, its one line on stderr (Hydra's log goes to stdout),
what is on disk afterwards, and that the resumed directory holds the same runs, bit for
bit, as an uninterrupted job (the oracle: a clean run of the same config elsewhere).
"""
from __future__ import annotations

import os
import shutil
import signal
import subprocess
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

from conftest import CLI, run_cli
from flush_hook import FlushHook
from it2exp.traces import completed_seeds as traces_completed

pytestmark = pytest.mark.slow  # each test starts, kills or fills up a CLI run

# A run of 300 s of the default loop takes about a second alone; one of 2,000 s several:
# long enough to interrupt a job between two flushed runs. Every 100th step is recorded,
# so their traces are as large as those of 3 s and 20 s runs at every step.
RUN = ["sim.horizon=300", "sim.record_every=100"]
LONG_RUN = ["sim.horizon=2000", "sim.record_every=100"]
# Six runs, one per batch.
JOB = [*RUN, "seeds=6", "batch_size=1"]


def _start(env, *args, **kwargs) -> subprocess.Popen:
    return subprocess.Popen([str(CLI), *map(str, args)], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, **kwargs)


def _wait_for(proc: subprocess.Popen, fragment: str, timeout: float = 300) -> list[str]:
    """Read the job's stdout (its log) until a line holds `fragment`."""
    seen, deadline = [], time.monotonic() + timeout
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line:
            raise AssertionError(f"the job ended before {fragment!r}: {''.join(seen)}{proc.stderr.read()}")
        seen.append(line)
        if fragment in line:
            return seen
    raise AssertionError(f"no {fragment!r} within {timeout} s")


def _children(pid: int) -> list[int]:
    path = Path(f"/proc/{pid}/task/{pid}/children")
    return [int(p) for p in path.read_text().split()] if path.exists() else []


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except FileNotFoundError:
        return False
    return state not in ("Z", "X")  # a zombie has exited (only its parent has not reaped it)


#: The engine's notice of a kernel compile, printed when loading the kernel takes over 3 s
#: (compiled/engine._ready): on a loaded machine a mere cache load does, so it is no part
#: of the one line a test expects of an interrupted job.
COMPILING = "it2exp: compiling the closed loop ("


def _own_lines(err: str) -> list[str]:
    """The job's stderr lines but the engine's compile notice (which the machine's load decides)."""
    return [line for line in err.strip().splitlines() if not line.startswith(COMPILING)]


def _wait_dead(pids, timeout: float = 20) -> list[int]:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and any(_alive(p) for p in pids):
        time.sleep(0.1)
    return [p for p in pids if _alive(p)]


def _runs(path: Path) -> dict:
    """run_id -> (datasets, attributes) of every complete run."""
    out = {}
    with h5py.File(path, "r") as h5:
        for rid, group in h5["runs"].items():
            if group.attrs.get("complete", False):
                out[rid] = ({k: group[k][()] for k in group},
                            {k: np.asarray(v) for k, v in group.attrs.items()})
    return out


def _assert_same_runs(a: Path, b: Path) -> None:
    ra, rb = _runs(a), _runs(b)
    assert sorted(ra) == sorted(rb)
    for rid in ra:
        (da, aa), (db, ab) = ra[rid], rb[rid]
        assert sorted(da) == sorted(db) and sorted(aa) == sorted(ab), rid
        for k in da:
            assert da[k].tobytes() == db[k].tobytes(), (rid, k)
        for k in aa:
            assert np.array_equal(aa[k], ab[k], equal_nan=aa[k].dtype.kind == "f"), (rid, k)


def _leftovers(root: Path) -> list[Path]:
    """Empty files and half-made copies: nothing of this kind may stay behind."""
    return [p for p in root.rglob("*") if p.is_file() and (p.stat().st_size == 0 and p.name != "it2exp-run.log"
                                                           or p.name.endswith((".new", ".part")))]


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> Path:
    """The oracle: the same six runs by one uninterrupted job."""
    out = tmp_path_factory.mktemp("reference") / "run"
    proc = run_cli(*JOB, "n_jobs=1", f"hydra.run.dir={out}")
    assert proc.returncode == 0, proc.stderr
    return out / "traces.h5"


def _assert_resumes(out: Path, reference: Path, recovered: str, n_jobs: int) -> None:
    """The same job again into `out` completes, says `recovered`, and holds the reference's runs."""
    resumed = run_cli(*JOB, f"n_jobs={n_jobs}", f"hydra.run.dir={out}")
    assert resumed.returncode == 0, resumed.stderr
    assert recovered in resumed.stdout
    _assert_same_runs(out / "traces.h5", reference)


def test_a_second_writer_is_refused_naming_the_holder(tmp_path, cli_env, reference):
    out = tmp_path / "run"
    first = _start(cli_env, *JOB, "n_jobs=1", f"hydra.run.dir={out}")
    _wait_for(first, "flushed 1/6")
    second = run_cli(*RUN, "seeds=1", "n_jobs=1", f"hydra.run.dir={out}")
    assert second.returncode == 2
    assert second.stderr.strip() == (f"error: hydra.run.dir: {out} is being written by another it2exp-run "
                                     f"(pid {first.pid}); wait for it to end or choose another hydra.run.dir")
    first.communicate(timeout=300)
    assert first.returncode == 0
    _assert_same_runs(out / "traces.h5", reference)  # the first job's six runs, none lost
    # the lock died with its holder: a third job resumes at once
    third = run_cli(*JOB, "n_jobs=1", f"hydra.run.dir={out}")
    assert third.returncode == 0 and "already complete" in third.stdout


def test_kill_9_leaves_no_worker_behind(tmp_path, cli_env, reference):
    """The workers are threads of the job's process (the engine releases the GIL), so a
    kill -9 of the job leaves no process behind: there is none besides it while it runs.
    The kill lands right after a flush, as the writer takes the next run (two threads
    deliver runs faster than one is written); the complete runs resume bit-exact."""
    out = tmp_path / "run"
    job = _start(cli_env, *JOB, "n_jobs=2", f"hydra.run.dir={out}")
    _wait_for(job, "flushed 2/6")
    assert _children(job.pid) == []
    job.kill()
    job.wait()
    _assert_resumes(out, reference, "complete runs recovered", n_jobs=2)


def test_sigterm_ends_the_job_in_one_line_and_it_resumes_bit_exact(tmp_path, cli_env, reference):
    """SIGTERM of a job on two worker threads, held by the runner's FIFO hook right after
    its second flushed batch (tests/flush_hook.py) while the threads simulate the next
    ones: exit 143, the one line, exactly the 2 flushed runs in traces.h5.tmp, no
    traces.h5; the same command resumes them bit-exact. (communicate's bound only catches
    a job that hangs.)"""
    out = tmp_path / "run"
    hook = FlushHook(tmp_path, cli_env)
    job = _start(hook.env, *JOB, "n_jobs=2", f"hydra.run.dir={out}")
    assert hook.wait(2, job) == (2, 6)
    workers = _children(job.pid)
    job.send_signal(signal.SIGTERM)
    out_log, err = job.communicate(timeout=600)  # a bound for a hung job, not an expected duration
    assert "on 2 threads" in out_log
    assert job.returncode == 128 + signal.SIGTERM
    assert _own_lines(err) == [f"interrupted (SIGTERM): the complete runs are kept in {out / 'traces.h5.tmp'}; "
                               "rerun the same command to resume"]
    assert _wait_dead(workers) == []
    assert len(traces_completed(out / "traces.h5.tmp")) == 2 and not (out / "traces.h5").exists()
    assert _leftovers(out) == []
    _assert_resumes(out, reference, "resuming: 2 complete runs recovered", n_jobs=2)


def test_ctrl_c_to_the_process_group_is_one_line(tmp_path, cli_env, reference):
    out = tmp_path / "run"
    job = _start(cli_env, *JOB, "n_jobs=2", f"hydra.run.dir={out}", start_new_session=True)
    _wait_for(job, "flushed 1/6")
    os.killpg(job.pid, signal.SIGINT)  # what a terminal's Ctrl-C does: every process of the group
    _, err = job.communicate(timeout=60)
    assert job.returncode == 128 + signal.SIGINT
    assert _own_lines(err) == [f"interrupted (SIGINT): the complete runs are kept in "
                               f"{out / 'traces.h5.tmp'}; rerun the same command to resume"]
    resumed = run_cli(*JOB, "n_jobs=1", f"hydra.run.dir={out}")
    assert resumed.returncode == 0, resumed.stderr
    _assert_same_runs(out / "traces.h5", reference)


def _corrupt(path: Path, run: str, dataset: str) -> None:
    """Overwrite 64 bytes inside the stored data of one dataset, as a failing disk might."""
    with h5py.File(path, "r") as h5:
        offset = h5["runs"][run][dataset].id.get_chunk_info(0).byte_offset
    fd = os.open(path, os.O_WRONLY)
    try:
        os.pwrite(fd, os.urandom(64), offset + 16)
    finally:
        os.close(fd)


def _refused_by_the_report(tmp_path: Path, reference: Path, run: str, dataset: str) -> Path:
    """A copy of the reference job with 64 random bytes in one dataset: the report exits 2
    naming the file, the run and the dataset. Returns the copy's directory."""
    out = tmp_path / "run"
    shutil.copytree(reference.parent, out)
    _corrupt(out / "traces.h5", run, dataset)
    report = subprocess.run([str(CLI.with_name("it2exp-report")), str(out), "--out", str(tmp_path / "rep"),
                             "--no-figures"], capture_output=True, text=True, timeout=300)
    assert report.returncode == 2
    line, = report.stderr.strip().splitlines()
    assert line.startswith(f"it2exp-report: error: {out / 'traces.h5'}: run {run}: dataset {dataset} fails its checksum")
    return out


def test_a_corrupt_run_is_refused_by_the_report_and_redone_on_resume(tmp_path, reference):
    out = _refused_by_the_report(tmp_path, reference, "seed_000003", "y")
    resumed = run_cli(*JOB, "n_jobs=1", f"hydra.run.dir={out}")
    assert resumed.returncode == 0, resumed.stderr
    assert f"a damaged run: {out / 'traces.h5'}: run seed_000003: dataset y fails its checksum" in resumed.stdout
    assert f"set aside 1 complete runs (damaged; seeds 3) in {out / 'traces.set-aside.h5'}" in resumed.stdout
    assert "1 simulated now, 5 resumed" in resumed.stdout
    _assert_same_runs(out / "traces.h5", reference)


def test_a_damaged_dataset_no_table_reads_is_refused_by_the_report_too(tmp_path, reference):
    _refused_by_the_report(tmp_path, reference, "seed_000005", "theta1_norm")


@pytest.fixture
def tmpfs(tmp_path):
    """A 1 MiB tmpfs (needs root and mount); skipped where it cannot be mounted."""
    mnt = tmp_path / "tmpfs"
    mnt.mkdir()
    if not shutil.which("mount") or subprocess.run(["mount", "-t", "tmpfs", "-o", "size=1m", "tmpfs", str(mnt)],
                                                   capture_output=True).returncode:
        pytest.skip("cannot mount a tmpfs here")
    yield mnt
    subprocess.run(["umount", "--lazy", str(mnt)], check=True)  # lazy: a failed test's job may still run


def _fill(directory: Path) -> Path:
    filler = directory / "filler"
    fd = os.open(filler, os.O_WRONLY | os.O_CREAT)
    try:
        while True:
            os.write(fd, b"\0" * 4096)
    except OSError:  # ENOSPC: the file system is full
        pass
    finally:
        os.close(fd)
    return filler


def test_a_job_too_large_for_the_disk_is_refused_before_it_starts(tmpfs):
    proc = run_cli(*LONG_RUN, "seeds=6", "n_jobs=1", f"hydra.run.dir={tmpfs / 'run'}")
    assert proc.returncode == 2
    line, = proc.stderr.strip().splitlines()
    assert line.startswith("error: seeds: 6 runs need ~") and "free for hydra.run.dir=" in line
    assert not (tmpfs / "run").exists()


def test_a_disk_that_fills_up_midway_ends_in_one_line_and_resumes(tmpfs, cli_env, reference):
    out = tmpfs / "run"
    job = _start(cli_env, *JOB, "n_jobs=1", f"hydra.run.dir={out}")
    _wait_for(job, "flushed 2/6")
    filler = _fill(tmpfs)
    _, err = job.communicate(timeout=300)
    assert job.returncode == 1
    line, = err.strip().splitlines()
    assert line.startswith(f"error: {out}: no space left for the next run"), line
    assert line.endswith("free some space and rerun to resume")
    assert not (out / "traces.h5").exists()  # nothing named traces.h5 that is not complete
    assert _leftovers(out) == []
    kept = (out / "traces.h5.tmp").read_bytes()
    retry = run_cli(*JOB, "n_jobs=1", f"hydra.run.dir={out}")  # the disk still full
    assert retry.returncode == 2
    line, = retry.stderr.strip().splitlines()
    assert line.startswith("error: seeds: 6 runs need ~") and " free for hydra.run.dir=" in line
    assert (out / "traces.h5.tmp").read_bytes() == kept and _leftovers(out) == []
    filler.unlink()
    _assert_resumes(out, reference, "complete runs recovered", n_jobs=1)


FILL_AFTER_RESERVING = """
import os, sys
import it2exp.runner as runner
reserve, calls = runner.reserve, []

def reserve_then_fill(path, nbytes):
    # another process fills the disk between the reservation of run 3 and HDF5's writes
    reserved = reserve(path, nbytes)
    calls.append(reserved)
    if len(calls) == 3:
        fd = os.open(os.path.join(os.path.dirname(path), "..", "filler"), os.O_WRONLY | os.O_CREAT)
        try:
            while True:
                os.write(fd, bytes(4096))
        except OSError:
            pass
        os.close(fd)
    return reserved

runner.reserve = reserve_then_fill
sys.argv = ["it2exp-run", *sys.argv[1:]]
runner.main()
"""


def test_a_disk_filled_between_the_reservation_and_the_write_loses_nothing(tmpfs, cli_env, reference):
    out = tmpfs / "run"
    proc = subprocess.run([str(CLI.with_name("python")), "-c", FILL_AFTER_RESERVING, *JOB, "n_jobs=1",
                           f"hydra.run.dir={out}"], env=cli_env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 1, proc.stderr
    line, = proc.stderr.strip().splitlines()  # no HDF5 error flood, no crash
    assert line.startswith(f"error: {out}: no space left for the next run"), line
    assert "flushed 3/6" in proc.stdout  # the run written into the reserved space is complete
    assert not (out / "traces.h5").exists() and _leftovers(out) == []
    (tmpfs / "filler").unlink()
    _assert_resumes(out, reference, "resuming: 3 complete runs recovered", n_jobs=1)
