"""Bad input that used to get through (issue 19): each is one line, `error: <key>: ...`,
exit code 2, and no directory made, before anything is simulated.

Oracles: the keys and constraints are the schema's documented ones; the first seed whose
uncertainty draw makes m1 negative is found here from the documented stream contract
(`numpy.random.SeedSequence(seed)`, first spawned child = the plant stream), not by the code.
"""
from __future__ import annotations

import shutil
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

from conftest import CLI, REPO, run_cli

pytestmark = pytest.mark.slow  # CLI runs in one module fixture

FAST = ["sim.horizon=1", "seeds=2", "n_jobs=1"]
ZERO_G = "plant.theta0.g=[" + ",".join(["[" + ",".join(["[" + ",".join(["0"] * 7) + "]"] * 2) + "]"] * 2) + "]"


def _first_negative_m1_seed(width: float, seeds: int) -> int:
    for seed in range(seeds):
        plant_stream = np.random.default_rng(np.random.SeedSequence(seed).spawn(4)[0])
        if 1.0 + plant_stream.uniform(-width, width) <= 0:
            return seed
    raise AssertionError("no seed draws a negative m1")


BAD_SEED = _first_negative_m1_seed(1.5, 40)

# (overrides, key, a fragment of the one-line constraint)
CASES = [
    (["hysteresis.b1=nan"], "hysteresis.b1", "finite"),
    (["hysteresis.w0=nan"], "hysteresis.w0", "finite"),
    (["delay.omega=nan"], "delay.omega", "finite"),
    (["delay.omega=inf"], "delay.omega", "finite"),
    (["reference.amplitude=[nan,1]"], "reference.amplitude", "finite"),
    (["reference.omega=[inf,1]"], "reference.omega", "finite"),
    (["plant.theta0.lr_offset=nan"], "plant.theta0.lr_offset", "finite"),
    (["disturbance.bandwidth=nan"], "disturbance.bandwidth", "> 0"),
    (["disturbance.bandwidth=-5"], "disturbance.bandwidth", "> 0"),
    (["+plant.uncertainty.m1=nan"], "plant.uncertainty.m1", "finite"),
    (["+plant.uncertainty.m1=1.5", "seeds=40"], "plant.uncertainty", f"seed {BAD_SEED} draws m1=-"),
    (["controller.epsilon=0", ZERO_G], "controller.epsilon", "singular"),
    (["sim.horizon=1e-12"], "sim.horizon", "at least one step"),
    (["approximator.delta=1e300"], "approximator.delta", "lower membership is 0"),
    (["plant.x0_noise_std=1e300"], "plant.x0_noise_std", "sim.divergence_bound"),
    (["seeds=[100000000000000000000]"], "seeds", "2**63-1"),
    (["+foo=1"], "foo", "not a key of the schema"),
    (["+sim.dtt=0.5"], "sim.dtt", "did you mean sim.dt?"),
    (["seeds=abc"], "seeds", "must be an integer count >= 1 or a list of integers, got 'abc'"),
    (["plant.x0=[nan,1,0.5,0]"], "plant.x0", "must be finite, got [nan, 1.0, 0.5, 0.0]"),
    (["sim.horizon=1e7"], "sim.horizon", "of memory"),
    (["seeds=1000000000"], "seeds", "on disk"),
    # values each check accepts that overflow float64 once the engine tabulates them (27.13)
    (["reference.omega=[1e308,1]"], "reference.omega", "1e+308 (output 1) overflows float64"),
    (["reference.omega=[1,1e200]"], "reference.omega", "1e+200 (output 2) overflows float64 in the reference's ω^2"),
    (["reference.amplitude=[1e300,1]", "reference.omega=[1e5,1]"], "reference.amplitude",  # (not in the issue)
     "1e+300 (output 1) overflows float64 in the reference's a ω^2"),
    (["disturbance.noise_std=1e308"], "disturbance.noise_std", "overflows float64 in the measurement noise"),
    # (not in the issue) a value that overflows in the design: the key found by restoring each
    (["controller.rho=1e308"], "controller.rho", "checking the config failed (OverflowError: "),
]


def _id(overrides) -> str:
    return " ".join(o if len(o) < 40 else o[:37] + "..." for o in overrides)


@pytest.fixture(scope="module")
def outcomes(tmp_path_factory):
    base = tmp_path_factory.mktemp("reliability_inputs")
    calls = {}
    for i, (overrides, _, _) in enumerate(CASES):
        calls[_id(overrides)] = (base / f"case{i}", [*FAST, *overrides, f"hydra.run.dir={base / f'case{i}'}"])
    with ThreadPoolExecutor(max_workers=2) as pool:
        procs = dict(zip(calls, pool.map(lambda item: run_cli(*item[1]), calls.values())))
    return {name: (calls[name][0], procs[name]) for name in calls}


@pytest.mark.parametrize("overrides,key,fragment", CASES, ids=[_id(o) for o, _, _ in CASES])
def test_refused_in_one_line_before_any_work(outcomes, overrides, key, fragment):
    out, proc = outcomes[_id(overrides)]
    assert proc.returncode == 2, (proc.stdout, proc.stderr)
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith(f"error: {key}: "), lines[0]
    assert fragment in lines[0], lines[0]
    assert not out.exists()  # nothing made: no directory, no traces file


def test_memory_and_disk_refusals_give_the_figures_and_the_knob(outcomes):
    memory = outcomes[_id(["sim.horizon=1e7"])][1].stderr
    assert "GiB of memory" in memory and "is available" in memory and "sim.record_every" in memory
    disk = outcomes[_id(["seeds=1000000000"])][1].stderr
    assert "1000000000 runs need" in disk and "free" in disk and "lower seeds" in disk


def test_a_multirun_job_error_refuses_the_sweep_before_any_job(tmp_path):
    """`it2exp-run -m ... 'reference.omega=[1,1],[1e308,1]'`: job #1's reference overflows
    once tabulated (Hydra used to print it as a warning of the callback and run the jobs).
    Exit 2, one line naming the key and the job, no sweep directory."""
    proc = run_cli("-m", *FAST, "reference.omega=[1,1],[1e308,1]", f"hydra.sweep.dir={tmp_path / 'sw'}")
    assert proc.returncode == 2, proc.stderr
    line, = proc.stderr.strip().splitlines()
    assert line.startswith("error: reference.omega: 1e+308 (output 1) overflows float64 "), line
    assert line.endswith(f"(job #1 [{' '.join(FAST)} reference.omega=[1e+308,1]])"), line  # as Hydra parses it
    assert not (tmp_path / "sw").exists()


def test_two_sweep_jobs_in_one_directory_are_refused_before_either_starts(tmp_path):
    proc = run_cli("-m", "hydra/launcher=joblib", *FAST, "approximator.reducer=km,eiasc",
                   "hydra.sweep.subdir=${approximator.kind}-${controller.kind}", f"hydra.sweep.dir={tmp_path / 'sw'}")
    assert proc.returncode == 2, (proc.stdout, proc.stderr)
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: hydra.sweep.subdir: "), proc.stderr
    assert "approximator.reducer=km" in lines[0] and "approximator.reducer=eiasc" in lines[0]
    assert str(tmp_path / "sw" / "it2-iait2f") in lines[0]
    assert not (tmp_path / "sw").exists()


def test_a_joblib_launcher_of_no_workers_is_refused_before_the_sweep_dir_is_made(tmp_path):
    """(27.13, not in the issue) `it2exp-run -m hydra/launcher=joblib hydra.launcher.n_jobs=0 ...`:
    joblib refused it only once Hydra had written multirun.yaml, as `error: overrides: n_jobs ==
    0 in Parallel has no meaning`, leaving the sweep directory. Exit 2, one line naming
    hydra.launcher.n_jobs, no directory."""
    out = tmp_path / "sw"
    proc = run_cli("-m", "hydra/launcher=joblib", "hydra.launcher.n_jobs=0", "approximator=it2,type1", *FAST,
                   f"hydra.sweep.dir={out}")
    assert proc.returncode == 2, proc.stderr
    line, = proc.stderr.strip().splitlines()
    assert line.startswith("error: hydra.launcher.n_jobs: must be a non-zero integer"), line
    assert not out.exists()


def test_distinct_sweep_directories_still_run(tmp_path):
    proc = run_cli("-m", *FAST, "approximator.reducer=km,eiasc", "hydra.sweep.subdir=${approximator.reducer}",
                   f"hydra.sweep.dir={tmp_path / 'sw'}")
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "sw" / "km" / "traces.h5").is_file() and (tmp_path / "sw" / "eiasc" / "traces.h5").is_file()


@pytest.mark.parametrize("overrides,key,value,kind,horizon", [
    (["disturbance.bandwidth=1e308"], "disturbance.bandwidth", "1e+308", "sinusoids", "20"),  # ω t beyond float64 within 20 s
    # (not in the issue) the amplitude: equal weights sqrt(2/4) 1e308, their sum 2.8e308
    (["disturbance.amplitude=1e308", "disturbance.n_components=4"], "disturbance.amplitude", "1e+308", "sinusoids", "20"),
    # (not in the issue) the band-limited kind: 64 Gaussian weights sqrt(2/64) 1e308 z_k, Σ |z_k| ~ 51
    (["disturbance=bandlimited", "disturbance.amplitude=1e308"], "disturbance.amplitude", "1e+308", "bandlimited", "20"),
    # (not in the issue) ω t finite at t = 1 s (ω < 1.7e308) but not at the last stage time
    # t = sim.horizon = 1.1 s (1.7e308 1.1 = 1.87e308 > 1.7977e308, float64's largest)
    (["disturbance=bandlimited", "disturbance.bandwidth=1.7e308", "sim.horizon=1.1"], "disturbance.bandwidth",
     "1.7e+308", "bandlimited", "1.1"),
], ids=["bandwidth", "amplitude", "bandlimited-amplitude", "bandlimited-bandwidth-last-stage"])
def test_a_disturbance_that_overflows_once_tabulated_is_named(tmp_path, overrides, key, value, kind, horizon):
    """`it2exp-run disturbance=sinusoids <value> sim.horizon=20`: each value passes its own
    check; d(t) is not finite at some stage time (a NaN d used to run on). Exit 2, one line
    naming the key, no directory."""
    out = tmp_path / "run"
    proc = run_cli("seeds=1", "n_jobs=1", "sim.horizon=20", "disturbance=sinusoids", *overrides, f"hydra.run.dir={out}")
    assert proc.returncode == 2, proc.stderr
    line, = proc.stderr.strip().splitlines()
    assert line.startswith(f"error: {key}: {value} overflows float64 in d(t) (kind {kind}) over sim.horizon={horizon}"), line
    assert not out.exists()


def test_a_disturbance_far_from_overflow_still_runs(tmp_path):
    """(not in the issue) `disturbance.bandwidth=1e306 sim.horizon=1`: ω t <= 1e306 and
    |d| <= 0.1 sqrt(2 3): finite, so not refused (the bound is not a blanket limit). Exit 0."""
    out = tmp_path / "run"
    proc = run_cli("seeds=1", "n_jobs=1", "sim.horizon=1", "disturbance=sinusoids", "disturbance.bandwidth=1e306",
                   f"hydra.run.dir={out}")
    assert proc.returncode == 0, proc.stderr
    assert (out / "traces.h5").is_file()


@pytest.mark.parametrize("overrides", [["delay=paper", "delay.omega=1e307", "sim.horizon=20"],
                                       ["experiment=case2", "delay.omega=1e308", "sim.horizon=2"]],
                         ids=["paper-1e307-20s", "case2-1e308-2s"])
def test_a_delay_whose_phase_overflows_is_named(tmp_path, overrides):
    """(27.13, not in the issue) `it2exp-run delay=paper delay.omega=1e307 sim.horizon=20`: ω t
    passes 1.8e308 at t = 17.98 s, τ(t) = a sin(ω t) is NaN from there, and the run was
    reported 'diverged' at 17.98 s, a divergence of the closed loop it never had. Exit 2, one
    line naming delay.omega, no directory."""
    out = tmp_path / "run"
    proc = run_cli("seeds=1", "n_jobs=1", *overrides, f"hydra.run.dir={out}")
    assert proc.returncode == 2, proc.stderr
    line, = proc.stderr.strip().splitlines()
    value, horizon = overrides[1].split("=")[1], overrides[2].split("=")[1]
    assert line == (f"error: delay.omega: {float(value):g} overflows float64 in the delay's ω t over "
                    f"sim.horizon={horizon}"), line
    assert not out.exists()


def test_an_unwritable_numba_cache_dir_is_one_line(tmp_path, cli_env):
    """`NUMBA_CACHE_DIR=<a file>/numba it2exp-run ...`: numba would cache elsewhere without a
    word. Exit 2, one line naming NUMBA_CACHE_DIR, no run directory, nothing made there."""
    blocked = tmp_path / "blocked"
    blocked.write_text("a file, not a directory")
    out = tmp_path / "run"
    proc = subprocess.run([str(CLI), *FAST, f"hydra.run.dir={out}"], env={**cli_env, "NUMBA_CACHE_DIR": str(blocked / "numba")},
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 2, proc.stderr
    line, = proc.stderr.strip().splitlines()
    assert line.startswith(f"error: NUMBA_CACHE_DIR: must be a writable directory; {blocked / 'numba'} cannot be "
                           "created: no file can be written in"), line
    assert not out.exists() and blocked.read_text() == "a file, not a directory"


def test_numba_with_no_writable_cache_at_all_is_one_line(tmp_path, cli_env):
    """NUMBA_CACHE_DIR unset, the package's own __pycache__ unusable (a copy of the package
    whose it2exp/compiled/__pycache__ is a file) and the user's cache under /proc: numba
    fails as it imports the loop ("no locator available"), which used to be `error: config:
    ... a value in it is out of the range`. Exit 2, one line naming NUMBA_CACHE_DIR, no
    run directory."""
    copy = tmp_path / "copy"
    shutil.copytree(REPO / "it2exp", copy / "it2exp", ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copytree(REPO / "conf", copy / "conf")
    (copy / "it2exp" / "compiled" / "__pycache__").write_text("not a directory")
    env = {k: v for k, v in cli_env.items() if k != "NUMBA_CACHE_DIR"}
    env.update(PYTHONPATH=str(copy), HOME="/proc/it2exp-test", XDG_CACHE_HOME="/proc/it2exp-test",
               IT2EXP_KERNEL_DIR=str(tmp_path / "kernels"))
    out = tmp_path / "run"
    proc = subprocess.run([sys.executable, "-m", "it2exp.runner", *FAST, f"hydra.run.dir={out}"], cwd=tmp_path,
                          env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 2, proc.stderr
    line, = proc.stderr.strip().splitlines()
    assert line.startswith("error: NUMBA_CACHE_DIR: numba finds no writable directory to cache the compiled loop in "
                           "(cannot cache function "), line
    assert line.endswith("set NUMBA_CACHE_DIR to a writable directory"), line
    assert not out.exists()


LAUNCHER_FAILS = """
import sys
import joblib
def refuse(self, iterable):  # what joblib does with n_jobs=0, before any job
    raise RuntimeError("the launcher refuses its settings")
joblib.Parallel.__call__ = refuse
import it2exp.runner as runner
sys.argv = ["it2exp-run", *sys.argv[1:]]
runner.main()
"""


@pytest.mark.parametrize("existed", [False, True], ids=["new", "existing"])
def test_a_launcher_that_fails_before_any_job_leaves_no_sweep_dir(tmp_path, existed):
    """(27.13, not in the issue) The mechanism behind `hydra.launcher.n_jobs=0`: a launcher that
    fails before any job (stubbed here), after Hydra wrote multirun.yaml into a new
    a/b/sweep: exit 2, one line, and neither a/b/sweep nor a/ is left. A sweep directory
    that existed (empty) is kept, emptied of what the sweep wrote."""
    import os

    out = tmp_path / "a" / "b" / "sweep"
    if existed:
        out.mkdir(parents=True)
    proc = subprocess.run([str(CLI.with_name("python")), "-c", LAUNCHER_FAILS, "-m", "hydra/launcher=joblib",
                           "approximator=it2,type1", *FAST, f"hydra.sweep.dir={out}"],
                          env={k: v for k, v in os.environ.items() if k != "HYDRA_FULL_ERROR"},
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 2, proc.stderr
    line, = proc.stderr.strip().splitlines()
    assert line == "error: overrides: the launcher refuses its settings", line
    if existed:
        assert out.is_dir() and not list(out.iterdir())
    else:
        assert not (tmp_path / "a").exists()
