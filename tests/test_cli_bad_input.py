"""Bad input: exit code != 0, a message naming the key and the constraint, no traces.h5 left.

Our own checks print exactly one line, `error: <key>: <constraint>`, and exit with 2;
Hydra's composition errors (unknown option, wrong type, unknown key, a string outside its
option set) keep Hydra's message.
The CLI invocations are independent, so one module fixture starts them all concurrently.
"""
from __future__ import annotations

import shutil
from concurrent.futures import ThreadPoolExecutor

import pytest

from conftest import TINY, run_cli


pytestmark = pytest.mark.slow  # about 20 CLI runs in one module fixture

# (overrides, key, a fragment of the constraint)
OURS = [
    (["sim.dt=0"], "sim.dt", "> 0"),
    (["sim.dt=-0.01"], "sim.dt", "> 0"),
    (["sim.horizon=1.005"], "sim.horizon", "multiple of sim.dt"),
    (["seeds=0"], "seeds", ">= 1"),
    (["n_jobs=0"], "n_jobs", ">= 1"),
    (["approximator.sigma=0"], "approximator.sigma", "> 0"),
    (["plant.gains.K_C=[[1,2]]"], "plant.gains.K_C", "shape"),
    (["hysteresis=case3", "hysteresis.c=0"], "hysteresis.c", "> 0"),
    (["hysteresis.c=-1"], "hysteresis.c", "> 0"),
    (["controller=slotine_li", "controller.slotine_li.Lambda=[0,2]"], "controller.slotine_li.Lambda", "> 0"),
    (["controller=baseline", "controller.g_min=0"], "controller.g_min", "> 0"),
    (["controller=pd", "errata.kc=printed"], "plant.gains", "not Hurwitz"),
    # 27.15: the value and the shape named as they are
    (["seeds={a:1}"], "seeds", "a list of integers, got {'a': 1}"),
    (["seeds=[[1]]"], "seeds", "got [[1]]"),  # (not in the issue)
    (["plant.theta0.f=[[1,2]]"], "plant.theta0.f", "must have shape (2, 7) (m outputs x M rules), got (1, 2)"),
    (["controller=slotine_li", "controller.slotine_li.a_hat0=[1,2]"], "controller.slotine_li.a_hat0",
     "must have shape (1, 4) (one list of the 4 regressor parameters), got (1, 2)"),
    (["plant.gains.K_O=[[1,2]]"], "plant.gains.K_O", "must have shape (4, 2) (n states x m outputs)"),  # (not in the issue)
]
HYDRAS = [
    (["plant=nope"], "plant", "nope"),
    (["sim.dt=abc"], "sim.dt", "abc"),
    (["sim.bogus=1"], "sim.bogus", "not in"),
    (["approximator.kind=foo"], "approximator.kind", "Invalid value 'foo', expected one of [it2, type1, none]"),
    (["controller=baseline", "controller.regularization=ridge"], "controller.regularization",
     "Invalid value 'ridge', expected one of [tikhonov, none]"),
    # (27.15, not in the issue) a flat list for a nested one: OmegaConf names the element by its
    # index alone (full_key 0), which used to print `error: config: ...`
    (["plant.theta0.f=[1,2]"], "plant.theta0.f", "int is not a ListConfig"),
    (["plant.theta0.g=[1,2]"], "plant.theta0.g", "int is not a ListConfig"),
]


def _id(overrides) -> str:
    return " ".join(overrides)


@pytest.fixture(scope="module")
def outcomes(tmp_path_factory, small_run):
    """name -> (case directory, completed process), all invocations run concurrently."""
    base = tmp_path_factory.mktemp("bad_input")
    calls = {}
    for overrides, _, _ in OURS + HYDRAS:
        case = base / f"case{len(calls)}"
        case.mkdir()
        calls[_id(overrides)] = (case, [*TINY, *overrides, f"hydra.run.dir={case / 'out'}"])

    case = base / "unwritable"
    case.mkdir()
    (case / "a_file").write_text("a regular file: nothing can be created below it, not even by root\n")
    calls["unwritable"] = (case, [*TINY, f"hydra.run.dir={case / 'a_file' / 'sub'}"])

    case = base / "unwritable_sweep"
    case.mkdir()
    (case / "a_file").write_text("x\n")
    calls["unwritable_sweep"] = (case, ["-m", "approximator=it2,type1", *TINY,
                                        f"hydra.sweep.dir={case / 'a_file' / 'sweep'}"])

    case = base / "other_config"
    shutil.copytree(small_run, case / "run")
    calls["other_config"] = (case, ["experiment=case3", "approximator=type1", "seeds=2", *TINY,
                                    f"hydra.run.dir={case / 'run'}"])

    case = base / "junk_traces"
    (case / "run").mkdir(parents=True)
    (case / "run" / "traces.h5").write_bytes(b"not an HDF5 file")
    calls["junk_traces"] = (case, [*TINY, f"hydra.run.dir={case / 'run'}"])

    case = base / "multirun_job"
    case.mkdir()
    calls["multirun_job"] = (case, ["-m", "approximator.sigma=0,1", *TINY, f"hydra.sweep.dir={case / 'sw'}"])

    with ThreadPoolExecutor(max_workers=4) as pool:
        procs = dict(zip(calls, pool.map(lambda item: run_cli(*item[1]), calls.values())))
    return {name: (calls[name][0], procs[name]) for name in calls}, small_run


def _no_traces(root, allowed=()) -> None:
    left = [p for p in root.rglob("traces.h5*") if not any(a in p.parts for a in allowed)]
    assert not left, left


def _one_error_line(proc, key: str) -> str:
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith(f"error: {key}: "), lines[0]
    return lines[0]


@pytest.mark.parametrize("overrides,key,fragment", OURS, ids=[_id(o) for o, _, _ in OURS])
def test_config_error_is_one_line_naming_the_key(outcomes, overrides, key, fragment):
    case, proc = outcomes[0][_id(overrides)]
    assert proc.returncode == 2, (proc.stdout, proc.stderr)
    assert fragment in _one_error_line(proc, key)
    _no_traces(case)
    assert not (case / "out").exists()  # checked before Hydra creates the run directory


@pytest.mark.parametrize("overrides,key,fragment", HYDRAS, ids=[_id(o) for o, _, _ in HYDRAS])
def test_hydra_composition_error_names_the_key(outcomes, overrides, key, fragment):
    """One line `error: <key>: ...` and exit 2, as our own checks (27.14), no directory."""
    case, proc = outcomes[0][_id(overrides)]
    assert proc.returncode == 2, proc.stderr
    assert fragment in _one_error_line(proc, key)
    assert not (case / "out").exists()
    assert "Traceback" not in proc.stderr
    _no_traces(case)


def test_unwritable_output_dir(outcomes):
    case, proc = outcomes[0]["unwritable"]
    assert proc.returncode == 2, proc.stderr
    assert "writable" in _one_error_line(proc, "hydra.run.dir")
    _no_traces(case)


def test_unwritable_sweep_dir(outcomes):
    case, proc = outcomes[0]["unwritable_sweep"]
    assert proc.returncode == 2, proc.stderr
    assert "writable" in _one_error_line(proc, "hydra.sweep.dir")
    _no_traces(case)


def test_traces_of_a_different_config_are_refused(outcomes):
    (case, proc), small_run = outcomes[0]["other_config"], outcomes[1]
    assert proc.returncode == 2, proc.stderr
    line = _one_error_line(proc, "hydra.run.dir")
    assert "different config" in line and "approximator.kind" in line
    assert "overwrite=true" in line and "another hydra.run.dir" in line
    run = case / "run"
    assert (run / "traces.h5").read_bytes() == (small_run / "traces.h5").read_bytes()  # untouched
    # refused before Hydra writes the job's config, so the run's provenance is intact too
    assert (run / ".hydra" / "config.yaml").read_bytes() == (small_run / ".hydra" / "config.yaml").read_bytes()
    assert not list(run.glob("traces.h5.tmp*"))


def test_unreadable_traces_file_is_refused(outcomes):
    case, proc = outcomes[0]["junk_traces"]
    assert proc.returncode == 2
    line = _one_error_line(proc, "hydra.run.dir")
    assert "not a readable traces file" in line and "overwrite=true" in line
    assert (case / "run" / "traces.h5").read_bytes() == b"not an HDF5 file"


def test_multirun_job_config_error_refuses_the_sweep(outcomes):
    """`-m approximator.sigma=0,1`: job #0 is bad, so no job runs (each job is checked
    before Hydra writes anything): exit 2, one line naming the job, no sweep directory."""
    case, proc = outcomes[0]["multirun_job"]
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.strip().splitlines() == [
        "error: approximator.sigma: must be finite and > 0, got 0.0 "
        f"(job #0 [approximator.sigma=0 {' '.join(TINY)}])"]
    assert not (case / "sw").exists()
