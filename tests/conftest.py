"""Shared fixtures: the repository paths, a CLI runner and one small run reused by several tests."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
CONF = REPO / "conf"
CLI = Path(sys.executable).with_name("it2exp-run")

# Overrides that keep a CLI run short: 1 s of simulated time, in-process.
TINY = ("sim.horizon=1.0", "n_jobs=1")

# The longest test files, longest first (from a `--durations=0` profile, setup and call summed
# per file, cold, 24 Dec). Under `make test` (xdist, --dist loadfile) a file is one worker's unit
# and the workers take files in collection order, so the longest start first and the short
# ones fill in around them (longest processing time first): the workers finish together
# instead of one starting the SLURM file while another runs out of files. The Makefile
# passes --no-loadscope-reorder, else xdist would order the files by their number of tests.
# Every other file follows in its usual order; the order changes no test's verdict.
LONGEST_FIRST = ("test_plugins.py", "test_engine_plants.py", "test_engine.py", "test_slurm.py",
                 "test_reliability_data.py", "test_comparators_report.py", "test_reproduction_guard.py",
                 "test_reliability_faults.py", "test_launchers.py", "test_montecarlo.py", "test_report_sweep.py",
                 "test_comparators.py", "test_reliability_exit_codes.py", "test_reliability_inputs.py",
                 "test_report_output.py", "test_pipeline.py", "test_reliability_loads.py", "test_ablation.py",
                 "test_reliability_report.py", "test_report_plot.py")


def pytest_collection_modifyitems(config, items):
    rank = {name: i for i, name in enumerate(LONGEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))  # stable: a file's own order kept


def cli_environment() -> dict:
    env = dict(os.environ)
    env.pop("HYDRA_FULL_ERROR", None)
    env.setdefault("PYTHONHASHSEED", "0")
    return env


def run_cli(*args, cwd=None, timeout=600) -> subprocess.CompletedProcess:
    """Run `it2exp-run *args`; returns the completed process (text stdout/stderr)."""
    return subprocess.run([str(CLI), *map(str, args)], cwd=cwd or REPO, env=cli_environment(), capture_output=True,
                          text=True, timeout=timeout)


@pytest.fixture(scope="session")
def cli():
    """The `run_cli` helper, as a fixture."""
    return run_cli


@pytest.fixture(scope="session")
def cli_env():
    """The environment the CLI runs with (for tests that start it with Popen)."""
    return cli_environment()


@pytest.fixture(scope="session")
def small_run(tmp_path_factory) -> Path:
    """One finished run directory: Case 3, IT2 + IAIT2F, seeds 0 and 1, 1 s horizon.

    Read-only for the tests that use it; copy it before writing into it.
    """
    out = tmp_path_factory.mktemp("small") / "case3" / "it2-iait2f"
    proc = run_cli("experiment=case3", "approximator=it2", "controller=iait2f", "seeds=2", *TINY,
                   f"hydra.run.dir={out}")
    assert proc.returncode == 0, proc.stderr
    assert (out / "traces.h5").is_file()
    return out
