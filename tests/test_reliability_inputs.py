"""Bad input that used to get through (issue 19): each is one line, `error: <key>: ...`,
exit code 2, and no directory made, before anything is simulated.

Oracles: the keys and constraints are the schema's documented ones; the first seed whose
uncertainty draw makes m1 negative is found here from the documented stream contract
(`numpy.random.SeedSequence(seed)`, first spawned child = the plant stream), not by the code.
"""
from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

from conftest import run_cli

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
    while its config is checked (not a ConfigError: Hydra used to print it as a warning of
    the callback and run the jobs). Exit 2, one line naming the job, no sweep directory."""
    proc = run_cli("-m", *FAST, "reference.omega=[1,1],[1e308,1]", f"hydra.sweep.dir={tmp_path / 'sw'}")
    assert proc.returncode == 2, proc.stderr
    line, = proc.stderr.strip().splitlines()
    assert line.startswith("error: config: checking the config failed (OverflowError: "), line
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


def test_distinct_sweep_directories_still_run(tmp_path):
    proc = run_cli("-m", *FAST, "approximator.reducer=km,eiasc", "hydra.sweep.subdir=${approximator.reducer}",
                   f"hydra.sweep.dir={tmp_path / 'sw'}")
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "sw" / "km" / "traces.h5").is_file() and (tmp_path / "sw" / "eiasc" / "traces.h5").is_file()
