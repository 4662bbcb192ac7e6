"""Nothing lost, nothing mislabelled (issue 27: 2-5, 9-11): each test states the command, its
exit code, its one line and what is left on disk. Inputs marked "(not in the issue)" are
other members of the class the issue names.
"""
from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

from it2exp import runner, traces

from conftest import CLI, TINY, cli_environment, run_cli
from flush_hook import FlushHook

pytestmark = pytest.mark.slow  # the CLI in subprocesses, as `slow` means (make test-fast leaves them out)

CASE3 = ["experiment=case3", *TINY]


def _tree(root: Path) -> dict[str, bytes]:
    """Every file below `root` (path -> bytes), except the writer lock and the job log."""
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*"))
            if p.is_file() and p.name not in (runner.LOCK, runner.LOG)}


def _one_line(proc, code: int = 2) -> str:
    assert proc.returncode == code, (proc.returncode, proc.stderr)
    line, = proc.stderr.strip().splitlines()
    return line


# A job run with `runner.code_fingerprint` returning another value: what a source edit does.
AS_OTHER_CODE = """
import sys
import it2exp.runner as runner
runner.code_fingerprint = lambda cfg=None: "0ther0c0de000000"
sys.argv = ["it2exp-run", *sys.argv[1:]]
runner.main()
"""


def _run_as_other_code(*args) -> subprocess.CompletedProcess:
    return subprocess.run([str(CLI.with_name("python")), "-c", AS_OTHER_CODE, *map(str, args)],
                          env=cli_environment(), capture_output=True, text=True, timeout=600)


def _groups(path: Path) -> dict[str, dict]:
    """group name -> {dataset: bytes} of every run group of a traces file."""
    with h5py.File(path, "r") as h5:
        return {rid: {k: g[k][()].tobytes() for k in g} for rid, g in h5["runs"].items()}


# ----- 27.2: a rerun after a source edit keeps the runs it was not asked for -------------
@pytest.fixture(scope="module")
def ten_runs(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("ten") / "run"
    proc = run_cli(*CASE3, "seeds=10", "perturbation=small", f"hydra.run.dir={out}")
    assert proc.returncode == 0, proc.stderr
    return out


def test_other_code_sets_the_runs_aside_in_a_named_file(ten_runs, tmp_path):
    """10 runs, then the code changes and `it2exp-run ... seeds=2` reruns: exit 0; traces.h5
    holds seeds 0, 1 of the new code; traces.set-aside.h5 holds all 10 old runs bit for bit
    (none deleted), and the log says so."""
    out = tmp_path / "run"
    shutil.copytree(ten_runs, out)
    old = _groups(out / "traces.h5")
    old_code = traces.read_traces(out / "traces.h5", datasets=False)[0]["code_fingerprint"]
    proc = _run_as_other_code(*CASE3, "seeds=2", "perturbation=small", f"hydra.run.dir={out}")
    assert proc.returncode == 0, proc.stderr
    assert (f"set aside 10 complete runs (other code ({old_code}); seeds 0, 1, 2, 3, 4, 5, 6, 7, 8, 9) in "
            f"{out / runner.SET_ASIDE}") in proc.stdout
    assert traces.completed_seeds(out / "traces.h5", {"code_fingerprint": "0ther0c0de000000"}) == [0, 1]
    assert traces.completed_seeds(out / "traces.h5") == [0, 1]
    kept = _groups(out / runner.SET_ASIDE)
    assert kept == {f"{rid}.{old_code}": data for rid, data in old.items()}
    assert traces.problems(out / "traces.h5") == []


def test_a_damaged_run_not_asked_for_is_set_aside(ten_runs, tmp_path):
    """(not in the issue) Seed 7's IAE edited with h5py, then `seeds=3` reruns: exit 0;
    seeds 0-2 and the 6 intact others stay in traces.h5, seed 7 moves to the set-aside file
    as seed_000007.damaged, with the reason."""
    out = tmp_path / "run"
    shutil.copytree(ten_runs, out)
    with h5py.File(out / "traces.h5", "a") as h5:
        h5["runs/seed_000007"].attrs["IAE"] = h5["runs/seed_000007"].attrs["IAE"] * 2
    proc = run_cli(*CASE3, "seeds=3", "perturbation=small", f"hydra.run.dir={out}")
    assert proc.returncode == 0, proc.stderr
    assert "set aside 1 complete runs (damaged; seeds 7)" in proc.stdout
    assert traces.completed_seeds(out / "traces.h5") == [0, 1, 2, 3, 4, 5, 6, 8, 9]
    with h5py.File(out / runner.SET_ASIDE, "r") as h5:
        assert list(h5["runs"]) == ["seed_000007.damaged"]
        assert "run_digest does not match" in h5["runs/seed_000007.damaged"].attrs["set_aside_because"]


def test_a_seed_damaged_twice_is_set_aside_twice(ten_runs, tmp_path):
    """(not in the issue) Seed 7 damaged, `seeds=3` (set aside), `seeds=10` (simulated
    again), damaged again otherwise, `seeds=3`: exit 0 each time; the set-aside file keeps
    both damaged copies (seed_000007.damaged and .damaged.2, each as it was), and the last
    log says so. The second copy used to be dropped without a word (its name was taken)."""
    out = tmp_path / "run"
    shutil.copytree(ten_runs, out)
    copies = []
    for factor in (2.0, 3.0):
        with h5py.File(out / "traces.h5", "a") as h5:
            h5["runs/seed_000007"].attrs["IAE"] = h5["runs/seed_000007"].attrs["IAE"] * factor
        copies.append(_groups(out / "traces.h5")["seed_000007"])
        proc = run_cli(*CASE3, "seeds=3", "perturbation=small", f"hydra.run.dir={out}")
        assert proc.returncode == 0, proc.stderr
        assert "set aside 1 complete runs (damaged; seeds 7)" in proc.stdout, proc.stdout
        if factor == 2.0:
            assert run_cli(*CASE3, "seeds=10", "perturbation=small", f"hydra.run.dir={out}").returncode == 0
    with h5py.File(out / runner.SET_ASIDE, "r") as h5:
        assert sorted(h5["runs"]) == ["seed_000007.damaged", "seed_000007.damaged.2"]
        ias = [h5[f"runs/{n}"].attrs["IAE"] for n in ("seed_000007.damaged", "seed_000007.damaged.2")]
    with h5py.File(ten_runs / "traces.h5", "r") as h5:
        iae = h5["runs/seed_000007"].attrs["IAE"]
    np.testing.assert_array_equal(ias[0], iae * 2.0)
    np.testing.assert_array_equal(ias[1], iae * 3.0)
    assert _groups(out / runner.SET_ASIDE) == {"seed_000007.damaged": copies[0], "seed_000007.damaged.2": copies[1]}
    assert traces.completed_seeds(out / "traces.h5") == [0, 1, 2, 3, 4, 5, 6, 8, 9]


def test_a_run_set_aside_already_is_dropped_with_a_line(ten_runs, tmp_path):
    """(not in the issue) Code A's 10 runs; code B reruns seeds=2 (A's 10 set aside); A again
    (B's 2 set aside); B again: A's seeds 0, 1 are in the set-aside file already, so they are
    dropped from traces.h5, and the log says so and where the copy is (it said nothing)."""
    out = tmp_path / "run"
    shutil.copytree(ten_runs, out)
    code_a = traces.read_traces(out / "traces.h5", datasets=False)[0]["code_fingerprint"]
    for as_b in (True, False, True):
        args = [*CASE3, "seeds=2", "perturbation=small", f"hydra.run.dir={out}"]
        proc = _run_as_other_code(*args) if as_b else run_cli(*args)
        assert proc.returncode == 0, proc.stderr
    assert (f"dropped 2 complete runs (other code ({code_a}); seeds 0, 1) from traces.h5: "
            f"{out / runner.SET_ASIDE} keeps a copy of each already") in proc.stdout, proc.stdout
    with h5py.File(out / runner.SET_ASIDE, "r") as h5:
        names = sorted(h5["runs"])
    assert names == sorted([f"seed_{s:06d}.{code_a}" for s in range(10)] +
                           ["seed_000000.0ther0c0de000000", "seed_000001.0ther0c0de000000"])
    assert traces.completed_seeds(out / "traces.h5", {"code_fingerprint": "0ther0c0de000000"}) == [0, 1]


def test_the_fingerprint_covers_the_code_that_computes_and_nothing_else():
    """A comment, a docstring or layout leaves the fingerprint; a changed number does not.
    Every module of the package the simulation imports is in COMPUTING_SOURCES, except the
    config schema and the option names (whose values the config hash covers); the runner,
    traces.py and the report are not."""
    code = '"""doc."""\ndef f(x):\n    """doc."""\n    return 2 * x  # twice\n'
    assert runner._code_of(code) == runner._code_of("def f(x):\n\n    return 2*x\n")
    assert runner._code_of(code) != runner._code_of("def f(x):\n    return 3 * x\n")
    root = Path(runner.__file__).parent
    covered = {p.relative_to(root).as_posix() for p in runner.computing_sources()}
    script = ("import sys, it2exp.experiment, it2exp.compiled; print('\\n'.join(m.__file__ for n, m in "
              "sys.modules.items() if n.startswith('it2exp') and getattr(m, '__file__', None)))")
    loaded = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=True).stdout.split()
    files = {Path(f).relative_to(root).as_posix() for f in loaded}
    exempt = {"__init__.py", "config.py", "options.py", "compose.py"}
    assert files - exempt <= covered, files - exempt - covered
    assert not covered & {"runner.py", "traces.py", "config.py", "stats.py"}
    assert not any(p.startswith("report/") for p in covered)


# ----- 27.3: .hydra provenance is never rewritten by a job that is refused ---------------
SWEEP = ["-m", "experiment=case1", "approximator=it2,type1", "seeds=1", "sim.horizon=0.5", "n_jobs=1"]


@pytest.fixture(scope="module")
def sweep(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("sweep") / "sw"
    proc = run_cli(*SWEEP, f"hydra.sweep.dir={out}")
    assert proc.returncode == 0, proc.stderr
    return out


def test_a_second_sweep_of_another_config_rewrites_nothing(sweep, tmp_path):
    """`it2exp-run -m ... controller=baseline` into a finished sweep directory: exit 2, one
    line naming job #0 and the differing key; multirun.yaml, every .hydra/ file and every
    traces.h5 are byte for byte those of the first sweep."""
    out = tmp_path / "sw"
    shutil.copytree(sweep, out)
    before = _tree(out)
    line = _one_line(run_cli(*SWEEP, "controller=baseline", f"hydra.sweep.dir={out}"))
    assert line.startswith(f"error: hydra.sweep.dir: {out / '0' / 'traces.h5'} holds runs of a different config "
                           "(differs in controller.kind)"), line
    assert "(job #0 [" in line
    assert _tree(out) == before


def test_a_reproduce_rerun_with_other_args_rewrites_nothing(tmp_path):
    """`make reproduce`'s layout (fixed cell directories), rerun with another REPRO_ARGS
    (`sim.dt=0.005`): exit 2, one line; the cells' files unchanged."""
    out = tmp_path / "rep"
    args = ["-m", "experiment=case3", "approximator=it2", "controller=iait2f,baseline", "seeds=1",
            "sim.horizon=0.5", "n_jobs=1", f"hydra.sweep.dir={out}",
            "hydra.sweep.subdir=${name}/${approximator.kind}-${controller.kind}"]
    assert run_cli(*args).returncode == 0
    before = _tree(out)
    line = _one_line(run_cli(*args, "sim.dt=0.005"))
    assert "holds runs of a different config (differs in sim.dt)" in line
    assert _tree(out) == before


def test_a_non_config_error_in_a_finished_directory_rewrites_nothing(small_run, tmp_path):
    """`it2exp-run ... controller.rho=1e308` into a finished run directory: the design
    overflows (an OverflowError, which Hydra used to turn into a callback warning before
    writing .hydra/ and failing): exit 2, one line naming the key, every file unchanged."""
    out = tmp_path / "run"
    shutil.copytree(small_run, out)
    before = _tree(out)
    line = _one_line(run_cli(*CASE3, "seeds=2", "controller.rho=1e308", f"hydra.run.dir={out}"))
    assert line.startswith("error: controller.rho: checking the config failed (OverflowError: "), line
    assert _tree(out) == before


MEMORY_ERROR_IN_THE_CHECKS = """
import sys
import it2exp.experiment as experiment
def design(cfg):
    raise MemoryError()
experiment.design = design
import it2exp.runner as runner
sys.argv = ["it2exp-run", *sys.argv[1:]]
runner.main()
"""


def test_a_memory_error_in_the_checks_of_a_finished_directory_rewrites_nothing(small_run, tmp_path):
    """The issue's example: a preflight failure that is not a ConfigError (a MemoryError in the
    design, raised here by a stub), `it2exp-run ... seeds=3` into a finished directory: exit 2,
    one line, no traceback; .hydra/, traces.h5 and metrics.csv byte for byte as they were."""
    out = tmp_path / "run"
    shutil.copytree(small_run, out)
    before = _tree(out)
    proc = subprocess.run([str(CLI.with_name("python")), "-c", MEMORY_ERROR_IN_THE_CHECKS, *CASE3, "seeds=3",
                           f"hydra.run.dir={out}"], env=cli_environment(), capture_output=True, text=True, timeout=600)
    line = _one_line(proc)
    assert line.startswith("error: config: checking the config failed (MemoryError: "), line
    assert _tree(out) == before


def test_a_concurrent_second_sweep_is_refused(tmp_path, cli_env):
    """(not in the issue) A second sweep into a sweep directory while the first runs (held
    after its first flush by the FIFO hook): exit 2, `error: hydra.sweep.dir: ... is being
    written by another it2exp-run (pid N)`, and it wrote nothing; the first then finishes."""
    out = tmp_path / "sw"
    hook = FlushHook(tmp_path, cli_env)
    first = subprocess.Popen([str(CLI), *SWEEP, f"hydra.sweep.dir={out}"], env=hook.env,
                             stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        hook.wait(1, first)
        before = _tree(out)
        line = _one_line(run_cli(*SWEEP, f"hydra.sweep.dir={out}"))
        assert line == (f"error: hydra.sweep.dir: {out} is being written by another it2exp-run (pid {first.pid}); "
                        "wait for it to end or choose another hydra.sweep.dir")
        assert _tree(out) == before
        hook.wait(2, first)  # the first sweep's second job
        hook.release(first)
    finally:
        _, err = first.communicate(timeout=600)
    assert first.returncode == 0, err
    assert sorted(str(p.relative_to(out)) for p in out.rglob("traces.h5")) == ["0/traces.h5", "1/traces.h5"]


def test_provenance_is_written_with_the_traces(small_run):
    """A finished job's .hydra/ holds Hydra's three files, and its config is the one the
    traces were computed with (same config_hash)."""
    files = sorted(p.name for p in (small_run / ".hydra").iterdir())
    assert files == ["config.yaml", "hydra.yaml", "overrides.yaml"]
    meta = traces.read_traces(small_run / "traces.h5", datasets=False)[0]
    assert runner._stored_config_hash(small_run / ".hydra" / "config.yaml") == meta["config_hash"]


# ----- 27.4: overwrite=true replaces the old traces only on success ----------------------
RAISE_IN_THE_JOB = """
import sys
import it2exp.experiment as experiment
def fail(*args, **kwargs):
    raise RuntimeError("a simulation that fails after the checks")
experiment.run_batch = fail
import it2exp.runner as runner
sys.argv = ["it2exp-run", *sys.argv[1:]]
runner.main()
"""


def test_overwrite_keeps_the_old_traces_when_the_new_job_fails(small_run, tmp_path):
    """`it2exp-run experiment=case1 ... overwrite=true` into a case-3 directory, the job
    failing after its checks (a RuntimeError in the simulation): exit 1; traces.h5,
    metrics.csv and .hydra/ are still the case-3 ones, byte for byte."""
    out = tmp_path / "run"
    shutil.copytree(small_run, out)
    before = _tree(out)
    proc = subprocess.run([str(CLI.with_name("python")), "-c", RAISE_IN_THE_JOB, "experiment=case1", "seeds=1",
                           *TINY, "overwrite=true", f"hydra.run.dir={out}"],
                          env=cli_environment(), capture_output=True, text=True, timeout=600)
    assert proc.returncode == 1, proc.stderr
    assert "RuntimeError: a simulation that fails after the checks" in proc.stderr
    after = _tree(out)
    assert {k: v for k, v in after.items() if k != "traces.h5.tmp"} == before


def test_overwrite_killed_midway_keeps_the_old_traces_and_resumes(small_run, tmp_path, cli_env):
    """(not in the issue) kill -9 of an overwrite=true job after its first flush: the old
    traces.h5 is intact; the same command resumes the new runs and only then replaces it."""
    out = tmp_path / "run"
    shutil.copytree(small_run, out)
    old = (out / "traces.h5").read_bytes()
    args = ["experiment=case1", "seeds=3", "batch_size=1", *TINY, "overwrite=true", f"hydra.run.dir={out}"]
    hook = FlushHook(tmp_path, cli_env)
    job = subprocess.Popen([str(CLI), *args], env=hook.env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        hook.wait(1, job)
        job.kill()
    finally:
        job.wait(timeout=600)
    assert (out / "traces.h5").read_bytes() == old
    assert traces.completed_seeds(out / "traces.h5.tmp") == [0]
    proc = run_cli(*args)
    assert proc.returncode == 0, proc.stderr
    assert "resuming: 1 complete runs recovered from traces.h5.tmp" in proc.stdout
    meta, runs = traces.read_traces(out / "traces.h5", datasets=False)
    assert "name: case1" in meta["config"] and list(runs) == ["seed_000000", "seed_000001", "seed_000002"]


# ----- 27.5: foreign files in a run directory are refused --------------------------------
@pytest.mark.parametrize("plant", [
    {"metrics.csv": b"seed,IAE_1\n0,1.0\n", ".hydra/config.yaml": b"name: theirs\nsim: {dt: 0.5}\n"},
    {"notes.txt": b"my notes\n"},  # (not in the issue)
    {"multirun.yaml": b"hydra: {}\n"},  # (not in the issue) a sweep's root
], ids=["metrics-and-hydra", "notes", "sweep-root"])
def test_foreign_files_in_the_run_dir_are_refused(tmp_path, plant):
    """Someone else's files in hydra.run.dir: exit 2, one line naming the directory, and
    the files are untouched; no traces are written."""
    out = tmp_path / "theirs"
    for name, data in plant.items():
        (out / name).parent.mkdir(parents=True, exist_ok=True)
        (out / name).write_bytes(data)
    line = _one_line(run_cli(*CASE3, f"hydra.run.dir={out}"))
    assert line.startswith(f"error: hydra.run.dir: {out}"), line
    assert "did not write" in line or "provenance of a different config" in line or "has no traces.h5" in line
    assert _tree(out) == {name: data for name, data in plant.items()}


@pytest.mark.parametrize("planted,fragment", [
    ("notes.txt", "{out} holds files this sweep does not write (notes.txt)"),
    ("0/notes.txt", "{out}/0 holds files it2exp-run did not write (notes.txt); choose another hydra.sweep.dir "
                    "(job #0 ["),
    ("1/metrics.csv", "{out}/1/metrics.csv has no traces.h5 beside it (not this job's); pass overwrite=true to "
                      "replace them, or choose another hydra.sweep.dir (job #1 ["),
], ids=["sweep-root", "job-dir", "job-metrics"])
def test_foreign_files_in_a_sweep_dir_are_refused(tmp_path, planted, fragment):
    """(not in the issue) Someone else's file in hydra.sweep.dir or in one of its job
    directories, then `it2exp-run -m approximator=it2,type1 ... hydra.sweep.dir=DIR`: exit 2,
    one line naming the directory (and the job), before any job runs; DIR holds the file only."""
    out = tmp_path / "sw"
    (out / planted).parent.mkdir(parents=True, exist_ok=True)
    (out / planted).write_bytes(b"seed,IAE_1\n0,1.0\n")
    line = _one_line(run_cli("-m", "approximator=it2,type1", *TINY, f"hydra.sweep.dir={out}"))
    assert line.startswith("error: hydra.sweep.dir: ") and fragment.format(out=out) in line, line
    assert _tree(out) == {planted: b"seed,IAE_1\n0,1.0\n"}


# ----- 27.9: edited attributes are not believed ------------------------------------------
def _edited(small_run, tmp_path, edit) -> Path:
    out = tmp_path / "run"
    shutil.copytree(small_run, out)
    with h5py.File(out / "traces.h5", "a") as h5:
        edit(h5)
    return out / "traces.h5"


def _set(path, value):
    def edit(h5):
        group, _, name = path.rpartition("/")
        group = group or "/"
        h5[group].attrs[name] = value if not callable(value) else value(h5[group].attrs[name])
    return edit


def _rewrite_y(h5):
    y = h5["runs/seed_000001/y"][()]
    del h5["runs/seed_000001/y"]
    h5["runs/seed_000001"].create_dataset("y", data=y + 0.1, fletcher32=True, chunks=y.shape)  # a valid checksum


EDITS = [
    ("IAE", _set("runs/seed_000000/IAE", lambda v: v * 0.5), "run seed_000000: IAE is "),
    ("status", _set("runs/seed_000000/status", "diverged"), "status 'diverged' with diverged_time nan"),
    ("seed", _set("runs/seed_000001/seed", 5), "run seed_000001: its seed attribute is 5"),
    ("deleted-group", lambda h5: h5.__delitem__("runs/seed_000001"), "the root seeds list 1 with no complete run"),
    ("dataset-rewritten", _rewrite_y, "run seed_000001: its attributes or datasets were changed"),
    ("root-seeds", _set("/seeds", np.array([0, 1, 2])), "the root seeds list 2 with no complete run"),  # (not in the issue)
    ("config", _set("/config", lambda v: v.replace("rho: 0.04", "rho: 0.08")),  # (not in the issue)
     "the config attribute does not match config_hash"),
    ("diverged_time", _set("runs/seed_000000/diverged_time", 0.5), "status 'ok' with diverged_time 0.5"),  # (not in the issue)
]


@pytest.mark.parametrize("name,edit,fragment", EDITS, ids=[e[0] for e in EDITS])
def test_verify_names_what_was_edited(small_run, tmp_path, name, edit, fragment):
    path = _edited(small_run, tmp_path, edit)
    with pytest.raises(traces.TracesInvalid) as raised:
        traces.verify(path)
    assert any(fragment in p for p in raised.value.problems), raised.value.problems
    assert str(path) in str(raised.value)


def test_verify_accepts_the_file_as_written(small_run):
    traces.verify(small_run / "traces.h5")


def test_the_metrics_recomputed_from_the_traces_catch_a_consistent_edit(small_run, tmp_path):
    """IAE edited and run_digest recomputed to match: the recomputation from the traces
    (recorded at every step here) still names IAE."""
    def edit(h5):
        group = h5["runs/seed_000000"]
        group.attrs["IAE"] = group.attrs["IAE"] + 1.0
        data = {k: group[k][()] for k in group}
        metrics = {k: group.attrs[k] for k in traces._attr(group.attrs["metric_names"])}
        group.attrs["run_digest"] = traces.run_digest(0, "ok", np.nan, metrics, data)
    path = _edited(small_run, tmp_path, edit)
    found = traces.problems(path)
    assert len(found) == 1 and found[0].startswith("run seed_000000: IAE is "), found


def test_resume_recomputes_an_edited_run(small_run, tmp_path):
    """`it2exp-run` (same command) into a directory whose seed 0 has a halved IAE: exit 0,
    the edited run set aside as damaged, seed 0 simulated again: IAE equals the original."""
    original = traces.read_traces(small_run / "traces.h5", datasets=False)[1]["seed_000000"]["metrics"]["IAE"]
    path = _edited(small_run, tmp_path, _set("runs/seed_000000/IAE", lambda v: v * 0.5))
    proc = run_cli("experiment=case3", "approximator=it2", "controller=iait2f", "seeds=2", *TINY,
                   f"hydra.run.dir={path.parent}")
    assert proc.returncode == 0, proc.stderr
    assert "set aside 1 complete runs (damaged; seeds 0)" in proc.stdout
    assert "(0 diverged; 1 simulated now, 1 resumed)" in proc.stdout
    traces.verify(path)
    assert np.array_equal(traces.read_traces(path, datasets=False)[1]["seed_000000"]["metrics"]["IAE"], original)


# ----- 27.10, 27.11: a start beyond the divergence bound; seeds without a random source ----
@pytest.mark.parametrize("overrides,key", [
    (["plant.x0=[1e300,1,0.5,0]"], "plant.x0"),
    (["sim.divergence_bound=0.9"], "plant.x0"),
    (["plant.xhat0=[1,0,2e6,0]"], "plant.xhat0"),  # (not in the issue)
    (["sim.divergence_bound=10"], "plant.theta0.g"),  # (not in the issue) case 3's theta_g22 holds 18
], ids=["x0-huge", "bound-below-x0", "xhat0", "theta0"])
def test_a_start_beyond_the_divergence_bound_is_refused(tmp_path, overrides, key):
    """exit 2, `error: <key>: must lie inside sim.divergence_bound=...`, no directory."""
    out = tmp_path / "run"
    line = _one_line(run_cli(*CASE3, *overrides, f"hydra.run.dir={out}"))
    assert line.startswith(f"error: {key}: must lie inside sim.divergence_bound="), line
    assert not out.exists()


@pytest.mark.parametrize("overrides,warned", [
    (["seeds=3"], True),
    (["seeds=[3,7]"], True),  # (not in the issue)
    (["seeds=3", "disturbance=sinusoids", "disturbance.amplitude=0"], True),  # (not in the issue) d = 0
    (["seeds=3", "perturbation=small"], False),
    (["seeds=3", "noise=small"], False),
    (["seeds=1"], False),
], ids=["3", "list", "zero-disturbance", "perturbation", "noise", "one"])
def test_seeds_without_a_random_source_are_warned(tmp_path, overrides, warned):
    """`it2exp-run experiment=case3 seeds=3`: exit 0, and the log names the sources to turn
    on, perturbation=small first; none with a random source or a single seed."""
    proc = run_cli(*CASE3, *overrides, f"hydra.run.dir={tmp_path / 'run'}")
    assert proc.returncode == 0, proc.stderr
    line = [ln for ln in proc.stdout.splitlines() if "no random source" in ln]
    assert bool(line) == warned, proc.stdout
    if warned:
        assert "turn one on: perturbation=small" in line[0] and "uncertainty=param10" in line[0]


def test_the_readme_seeds_examples_have_a_random_source():
    """Every README command with seeds=N (N > 1) turns on a random source."""
    from it2exp.compose import compose

    text = (Path(runner.__file__).parents[1] / "README.md").read_text()
    commands = [ln.strip() for ln in text.splitlines() if ln.strip().startswith("it2exp-run ")
                and " seeds=" in ln and "-m" not in ln.split()[:2]]
    assert commands
    for command in commands:
        overrides = [a for a in command.split()[1:] if "=" in a and not a.startswith("hydra.")]
        cfg = compose(overrides)
        if isinstance(cfg.seeds, int) and cfg.seeds > 1:
            assert runner.random_sources(cfg), command


# ----- 27.16: files get the user's umask (it2exp-run's too) ------------------------------
@pytest.mark.parametrize("umask,mode", [(0o027, 0o640), (0o002, 0o664)])
def test_a_runs_files_get_the_users_umask(tmp_path, umask, mode):
    """(not in the issue: the report's files are tested in test_report_output.py) `umask
    027; it2exp-run ...`: exit 0; traces.h5, metrics.csv, the log, the lock and .hydra/'s
    three files are all 0640 (0664 under umask 002), the directories 0750 (0775)."""
    import os

    out = tmp_path / "run"
    proc = subprocess.run([str(CLI), *TINY, f"hydra.run.dir={out}"], env=cli_environment(), capture_output=True,
                          text=True, timeout=600, preexec_fn=lambda: os.umask(umask))
    assert proc.returncode == 0, proc.stderr
    files = {p.relative_to(out).as_posix(): oct(p.stat().st_mode & 0o777) for p in out.rglob("*") if p.is_file()}
    assert set(files) == {"traces.h5", "metrics.csv", runner.LOG, runner.LOCK, ".hydra/config.yaml",
                          ".hydra/hydra.yaml", ".hydra/overrides.yaml"}, files
    assert set(files.values()) == {oct(mode)}, files
    assert {oct(d.stat().st_mode & 0o777) for d in (out, out / ".hydra")} == {oct(0o777 & ~umask)}
