"""The README's cluster commands on a real single-node SLURM cluster (tests/slurm_cluster.py):
the seed-split sweep and the Monte Carlo batches equal the same runs made locally, a job
that hits its time limit and a job cancelled with scancel resume when the same command is
resubmitted, and a job with a bad config fails the sweep with one line.

The cluster is started once for this file (installing Slurm, munge, slurmdbd and MariaDB
with apt when missing, as root). Where it cannot be had these tests skip with the reason;
IT2EXP_REQUIRE_SLURM=1 (set by .ci/run) makes that a failure.
"""
from __future__ import annotations

import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
from pathlib import Path

import h5py
import pytest

import slurm_cluster
from conftest import CLI, cli_environment, run_cli
from flush_hook import FlushHook

pytestmark = pytest.mark.slow

# The README's submitit_slurm settings, sized for this one small node.
SLURM = ["-m", "hydra/launcher=submitit_slurm", "hydra.launcher.partition=cpu", "hydra.launcher.cpus_per_task=1",
         "hydra.launcher.mem_gb=1", "n_jobs=1"]
# One job of short runs flushed one by one (batch_size=1) and held by the runner's flush
# hook (tests/flush_hook.py) after its HELD-th: the time limit and scancel land there, mid-job,
# whatever the machine's load, so a handful of runs suffices (the job's length is not what
# ends it, the hold is).
LONG = ["experiment=case3", "approximator=it2", "sim.horizon=20", "sim.record_every=100"]
LONG_SEEDS = 8
HELD = 3


@pytest.fixture(scope="module")
def slurm():
    """The running cluster, for this file's tests; SLURM_CONF is set for this process (and
    so for run_cli). A SIGTERM (a CI timeout) stops the daemons too: it is turned into the
    KeyboardInterrupt on which pytest still tears fixtures down."""
    try:
        if os.geteuid() != 0:
            raise slurm_cluster.Unavailable("starting the SLURM daemons needs root")
        installed = slurm_cluster.ensure_installed()
    except slurm_cluster.Unavailable as exc:
        if os.environ.get("IT2EXP_REQUIRE_SLURM") == "1":
            pytest.fail(f"IT2EXP_REQUIRE_SLURM=1 but no SLURM cluster: {exc}")
        pytest.skip(f"no SLURM cluster: {exc}")
    root = Path(tempfile.mkdtemp(prefix="it2exp-slurm-"))
    cluster = slurm_cluster.Cluster(root)
    up = cluster.start()
    print(f"\nSLURM: installed in {installed:.1f} s, cluster up in {up:.1f} s ({root})")
    saved = os.environ.get("SLURM_CONF")
    os.environ["SLURM_CONF"] = str(cluster.conf)
    on_term = signal.signal(signal.SIGTERM, signal.default_int_handler)
    try:
        yield cluster
    finally:
        signal.signal(signal.SIGTERM, on_term)
        cluster.stop()
        if saved is None:
            os.environ.pop("SLURM_CONF")
        else:
            os.environ["SLURM_CONF"] = saved
        shutil.rmtree(root, ignore_errors=True)


def _runs(sweep: Path, name: str = "traces.h5") -> dict:
    """(approximator kind, controller kind, seed) -> the run's attributes and datasets as
    bytes, from every `name` file under `sweep`, read with h5py directly. A seed found
    twice in one cell fails."""
    out = {}
    for path in sorted(sweep.rglob(name)):
        with h5py.File(path, "r") as h5:
            config = h5.attrs["config"]
            kind = re.search(r"^approximator:\n(?:  .*\n)*?  kind: (\w+)", config, re.M).group(1)
            ctrl = re.search(r"^controller:\n(?:  .*\n)*?  kind: (\w+)", config, re.M).group(1)
            for group in h5["runs"].values():
                key = (kind, ctrl, int(group.attrs["seed"]))
                assert key not in out, f"{key} twice (second in {path})"
                out[key] = {"attrs": {k: repr(v) for k, v in group.attrs.items()},
                            "data": {k: (d.dtype.str, d.shape, d[()].tobytes()) for k, d in group.items()}}
    return out


def _seeds(seeds) -> str:
    return "[" + ",".join(map(str, seeds)) + "]"


# --------------------------------------------------------------------------- README commands
def test_seed_split_sweep_equals_the_same_seeds_run_locally(slurm, tmp_path):
    """README "Sweeps": case 3, type-1 and IT2, two seed lists, one SLURM job each."""
    common = ["experiment=case3", "approximator=type1,it2", "sim.horizon=0.5"]
    sweep = tmp_path / "case3_seeds"
    proc = run_cli(*SLURM, "hydra.launcher.timeout_min=10", *common, "seeds=[0,1],[2,3]", "name=case3_seeds",
                   f"hydra.sweep.dir={sweep}", timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert len(list((sweep / ".submitit").glob("*_[0-3]"))) == 4  # four array tasks went through SLURM
    local = tmp_path / "local"
    proc = run_cli("-m", "n_jobs=1", *common, "seeds=4", f"hydra.sweep.dir={local}")
    assert proc.returncode == 0, proc.stderr
    on_slurm, here = _runs(sweep), _runs(local)
    assert sorted(on_slurm) == sorted(here) and len(here) == 8
    for key in here:
        assert on_slurm[key] == here[key], key


def test_montecarlo_batches_merge_into_the_local_page(slurm, tmp_path):
    """README "On a cluster", shrunk to case 3 (its 4 cells) and two batches of 2 seeds: the
    page of the 8 batch directories equals the page of one local run per cell, except its
    list of source files."""
    common = ["experiment=[case3,montecarlo]", "approximator=it2,type1", "controller=iait2f,baseline",
              "batch_size=13", "sim.horizon=0.2"]
    sweep, local = tmp_path / "mc_slurm", tmp_path / "mc_local"
    proc = run_cli(*SLURM, "hydra.launcher.timeout_min=30", *common, "seeds=[0,1],[2,3]", f"hydra.sweep.dir={sweep}",
                   "hydra.sweep.subdir=${name}/${approximator.kind}-${controller.kind}/batch${hydra.job.num}",
                   timeout=600)
    assert proc.returncode == 0, proc.stderr
    assert len(list(sweep.rglob("batch*/traces.h5"))) == 8
    proc = run_cli("-m", "n_jobs=1", *common, "seeds=4", f"hydra.sweep.dir={local}",
                   "hydra.sweep.subdir=${name}/${approximator.kind}-${controller.kind}")
    assert proc.returncode == 0, proc.stderr
    report = Path(CLI).with_name("it2exp-report")
    pages = {}
    for name, root in (("slurm", sweep), ("local", local)):
        out = tmp_path / f"page_{name}"
        done = subprocess.run([str(report), "montecarlo", str(root), "--out", str(out), "--no-figures"],
                              env=cli_environment(), capture_output=True, text=True, timeout=300)
        assert done.returncode == 0, done.stderr
        text = (out / "README.md").read_text()
        body, sources = text.split("\n## Sources\n")
        assert sources.count("(4 runs)") == 4, sources
        assert sources.count("/traces.h5") == (8 if name == "slurm" else 4), sources
        pages[name] = (body, (out / "summary.csv").read_text(), (out / "paired.csv").read_text())
    assert pages["slurm"] == pages["local"]


# --------------------------------------------------------------------------- interrupted jobs
@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory) -> dict:
    """The long job's runs, made locally in one go and in one batch (the oracle for the
    resumed jobs; a run does not depend on its batch)."""
    out = tmp_path_factory.mktemp("uninterrupted")
    proc = run_cli(*LONG, f"seeds={LONG_SEEDS}", f"batch_size={LONG_SEEDS}", "n_jobs=1", f"hydra.run.dir={out}")
    assert proc.returncode == 0, proc.stderr
    return _runs(out)


def _complete(job_dir: Path) -> list[int]:
    """Seeds of the complete runs left in a job's traces.h5.tmp (none: [])."""
    tmp = job_dir / "traces.h5.tmp"
    if not tmp.exists():
        return []
    with h5py.File(tmp, "r") as h5:
        return sorted(int(g.attrs["seed"]) for g in h5["runs"].values() if g.attrs.get("complete", False))


def _resumed(log: str) -> list[int]:
    return [int(n) for n in re.findall(r"resuming: (\d+) complete runs recovered", log)]


def _check_final(job_dir: Path, uninterrupted: dict, seeds: int) -> None:
    assert not (job_dir / "traces.h5.tmp").exists()
    with h5py.File(job_dir / "traces.h5", "r") as h5:
        assert len(h5["runs"]) == seeds and h5.attrs["seeds"].tolist() == list(range(seeds))
    final = _runs(job_dir)
    assert sorted(final) == sorted(k for k in uninterrupted if k[2] < seeds)
    for key, run in final.items():
        assert run == uninterrupted[key], key
    assert len((job_dir / "metrics.csv").read_text().splitlines()) == seeds + 1


def _job_id(sweep: Path) -> str:
    """The SLURM job id of a sweep's one job (submitit names its folder by it)."""
    ids = [p.name for p in (sweep / ".submitit").iterdir() if p.name.isdigit()]
    assert len(ids) == 1, ids
    return ids[0]


def _held_then(slurm, command: list, hook: FlushHook, action) -> tuple[int, str]:
    """Start the sweep with the hook, wait until its job holds after its HELD-th flushed run,
    call `action(job_id)`, and return the sweep's exit code and stderr once it ends."""
    with subprocess.Popen([str(CLI), *command], env=hook.env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                          text=True) as sweeping:
        try:
            assert hook.wait(HELD, sweeping) == (HELD, LONG_SEEDS)
            action(_job_id(Path(command[-1].partition("=")[2])))
            _, stderr = sweeping.communicate(timeout=300)
        finally:
            if sweeping.poll() is None:
                sweeping.kill()
    return sweeping.returncode, stderr


def _resubmitted(command: list, job: Path, uninterrupted: dict) -> None:
    """The same command again (without the hook) completes the job from the HELD runs left
    complete, simulating only the rest; the result equals the uninterrupted run's."""
    seen = len(_read(job / "it2exp-run.log"))
    proc = run_cli(*command, timeout=300)
    assert proc.returncode == 0, proc.stderr
    part = _read(job / "it2exp-run.log")[seen:]  # this attempt's lines: Hydra appends to the job's log
    assert _resumed(part) == [HELD], part
    assert re.findall(r"simulating (\d+) runs", part) == [str(LONG_SEEDS - HELD)], part
    _check_final(job, uninterrupted, LONG_SEEDS)


def test_a_job_past_its_time_limit_resumes_when_resubmitted(slurm, tmp_path, uninterrupted):
    """A job held after its HELD-th run gets its time limit lowered to 1 min, already less
    than the time left to it (scontrol update, as an administrator would): slurmctld's
    time-limit check sends it submitit's time-limit signal (USR2, 90 s before the end), on
    which submitit ends it, timed out, with its finished runs in traces.h5.tmp; the same
    command again resumes from them and completes the job; the result equals the
    uninterrupted run's. The message is submitit's USR2 handler's, and USR2 comes only from
    the `--signal=USR2@90` submitit asks SLURM for. (Holding the job, rather than giving it
    more work than a 1-min limit allows, makes the limit land mid-job at any load, and
    costs 8 short runs instead of 160 long ones.)"""
    sweep = tmp_path / "timeout"
    command = [*SLURM, "hydra.launcher.timeout_min=10", *LONG, "batch_size=1", f"seeds={LONG_SEEDS}",
               f"hydra.sweep.dir={sweep}"]
    lowered = {}

    def lower_the_limit(job_id):
        subprocess.run(["scontrol", "update", f"JobId={job_id}", "TimeLimit=1"], env=slurm.env, check=True)
        lowered["limit"] = _run_slurm(slurm, "squeue", "-h", "-j", job_id, "-o", "%l")

    rc, stderr = _held_then(slurm, command, FlushHook(tmp_path, cli_environment()), lower_the_limit)
    assert lowered["limit"] == "1:00", lowered  # the limit slurmctld holds for the job
    assert rc != 0 and "Job not requeued because: timed-out" in stderr, stderr[-3000:]
    job = sweep / "0"
    assert _complete(job) == list(range(HELD))  # the held runs, nothing after them
    _resubmitted(command, job, uninterrupted)


def test_a_job_cancelled_with_scancel_resumes_when_resubmitted(slurm, tmp_path, uninterrupted):
    """scancel of a job held after its HELD-th run (submitit ignores the SIGTERM; SLURM
    SIGKILLs the job KillWait = 5 s later): the sweep fails with the job CANCELLED, the
    finished runs stay in traces.h5.tmp, and the same command again completes the job from
    them."""
    sweep = tmp_path / "scancel"
    command = [*SLURM, "hydra.launcher.timeout_min=10", *LONG, "batch_size=1", f"seeds={LONG_SEEDS}",
               f"hydra.sweep.dir={sweep}"]
    rc, stderr = _held_then(slurm, command, FlushHook(tmp_path, cli_environment()),
                            lambda job_id: subprocess.run(["scancel", job_id], env=slurm.env, check=True))
    assert rc != 0 and "state: CANCELLED" in stderr, stderr[-3000:]
    job = sweep / "0"
    assert _complete(job) == list(range(HELD))
    _resubmitted(command, job, uninterrupted)


def _run_slurm(slurm, *cmd) -> str:
    return subprocess.run(cmd, env=slurm.env, capture_output=True, text=True, check=True).stdout.strip()


def _read(path: Path) -> str:
    return path.read_text() if path.exists() else ""


# --------------------------------------------------------------------------- a failing job
def test_a_job_with_a_bad_config_fails_the_sweep_in_one_line(slurm, tmp_path):
    """sigma = 0 passes Hydra's composition and is refused by the sweep's check of every job,
    before anything is submitted to the cluster (issue 27.3): one line naming the job, its
    overrides and the reason, exit code 2, no traceback, no job run and no sweep directory."""
    sweep = tmp_path / "bad"
    proc = run_cli(*SLURM, "hydra.launcher.timeout_min=10", "experiment=case3", "approximator.sigma=0,1", "seeds=1",
                   "sim.horizon=0.5", f"hydra.sweep.dir={sweep}", timeout=180)
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr, proc.stderr
    lines = [line for line in proc.stderr.splitlines() if line.startswith("error:")]
    assert len(lines) == 1, proc.stderr
    assert re.fullmatch(r"error: approximator\.sigma: must be finite and > 0, got 0\.0 "
                        r"\(job #0 \[.*approximator\.sigma=0 .*\]\)", lines[0]), lines[0]
    assert not sweep.exists()


# --------------------------------------------------------------------------- without a cluster
@pytest.mark.parametrize("required", ["", "1"])
def test_without_root_the_tests_skip_or_with_IT2EXP_REQUIRE_SLURM_fail(tmp_path, required):
    """One of the tests above, in a pytest whose os.geteuid() says it is not root."""
    code = ("import os, sys, pytest; os.geteuid = lambda: 1000; "
            f"sys.exit(pytest.main(['-q', '-rsE', '-p', 'no:cacheprovider', '-k', 'seed_split', {__file__!r}]))")
    env = dict(cli_environment(), IT2EXP_REQUIRE_SLURM=required)
    env.pop("PYTEST_ADDOPTS", None)  # the outer run's arguments are not the inner one's
    proc = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True,
                          timeout=120)
    reason = "no SLURM cluster: starting the SLURM daemons needs root"
    if required:
        assert proc.returncode == 1 and "1 error" in proc.stdout, proc.stdout
        assert f"IT2EXP_REQUIRE_SLURM=1 but {reason}" in proc.stdout, proc.stdout
    else:
        assert proc.returncode == 0 and "1 skipped" in proc.stdout, proc.stdout
        assert re.search(rf"SKIPPED \[1\] .*: {reason}$", proc.stdout, re.M), proc.stdout
