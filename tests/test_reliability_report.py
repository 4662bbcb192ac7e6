"""The report's output directory and input paths (issue 19), the size estimate against a
real traces file, and the progress line written when stderr is not a terminal."""
from __future__ import annotations

import logging
import subprocess
import threading

import pytest

from conftest import CLI, REPO, run_cli

from it2exp import runner
from it2exp.compose import compose

REPORT = CLI.with_name("it2exp-report")


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("report_inputs") / "run"
    proc = run_cli("sim.horizon=1", "seeds=2", "n_jobs=1", f"hydra.run.dir={out}")
    assert proc.returncode == 0, proc.stderr
    return out


def _report(*args, cwd):
    return subprocess.run([str(REPORT), *map(str, args)], cwd=cwd, capture_output=True, text=True, timeout=300)


def _one_error(proc) -> str:
    assert proc.returncode == 2, (proc.stdout, proc.stderr)
    line, = proc.stderr.strip().splitlines()
    assert line.startswith("it2exp-report: error: "), line
    return line


def test_without_out_a_foreign_reports_directory_is_not_overwritten(tmp_path, run_dir):
    (tmp_path / "reports").mkdir()
    (tmp_path / "reports" / "notes.md").write_text("mine\n")
    line = _one_error(_report(run_dir, "--no-figures", cwd=tmp_path))
    assert "--out reports: holds files the report did not write (notes.md)" in line
    assert [p.name for p in (tmp_path / "reports").iterdir()] == ["notes.md"]
    assert (tmp_path / "reports" / "notes.md").read_text() == "mine\n"


@pytest.mark.slow
def test_a_report_directory_is_rewritten_and_lists_what_it_wrote(tmp_path, run_dir):
    assert _report(run_dir, "--no-figures", cwd=tmp_path).returncode == 0  # a new directory
    written = (tmp_path / "reports" / ".it2exp-report").read_text().split()
    assert "REPRODUCTION.md" in written and "claims.json" in written and "table1.md" in written
    assert sorted(written) == sorted(p.name for p in (tmp_path / "reports").iterdir() if p.name != ".it2exp-report")
    again = _report(run_dir, "--no-figures", cwd=tmp_path)
    assert again.returncode == 0, again.stderr


def test_the_repository_reports_directory_is_a_report_directory():
    # `make reproduce` writes --out reports: its manifest names only generated files
    written = (REPO / "reports" / ".it2exp-report").read_text().split()
    assert "REPRODUCTION.md" in written and "ERRATA.md" not in written and "FINDINGS.md" not in written
    assert all((REPO / "reports" / name).is_file() for name in written)


@pytest.mark.parametrize("out,fragment", [("/proc/x", "--out /proc/x: cannot create the directory"),
                                          ("a_file", "--out a_file: exists and is not a directory")])
def test_an_unusable_out_is_one_line(tmp_path, run_dir, out, fragment):
    (tmp_path / "a_file").write_text("x\n")
    assert fragment in _one_error(_report(run_dir, "--out", out, "--no-figures", cwd=tmp_path))
    assert (tmp_path / "a_file").read_text() == "x\n"


def test_a_missing_input_path_is_named(tmp_path):
    line = _one_error(_report(tmp_path / "nonexistent", "--out", tmp_path / "rep", cwd=tmp_path))
    assert line == f"it2exp-report: error: {tmp_path / 'nonexistent'}: does not exist"
    assert not (tmp_path / "rep").exists()


def test_the_disk_estimate_bounds_a_real_traces_file(run_dir):
    # two runs of 101 recorded steps of robot2dof (n = 4, m = 2): 2*101*(4 + 4*2 + 2*4) floats of data
    cfg = compose(["sim.horizon=1", "seeds=2", "n_jobs=1"])
    disk, memory = runner.job_size(cfg, 2)
    size = (run_dir / "traces.h5").stat().st_size
    assert 2 * 101 * 20 * 8 < size <= disk
    assert memory >= 2 * 101 * 20 * 8


def test_progress_is_logged_at_a_steady_interval_off_a_terminal():
    """Off a terminal, Progress logs a line from its timer thread at every interval while
    no run finishes: the test waits for the second such line (a logging handler's event,
    whatever the machine's load), then checks both say 2/8 runs and an ETA."""
    lines, two = [], threading.Event()

    class Collect(logging.Handler):
        def emit(self, record):
            if record.getMessage().startswith("progress:"):
                lines.append(record.getMessage())
                if len(lines) >= 2:
                    two.set()

    logger = logging.getLogger("it2exp.runner")
    handler, level = Collect(), logger.level
    logger.addHandler(handler)
    logger.setLevel(logging.INFO)
    try:
        progress = runner.Progress(total=8, desc="test", interval=0.05)
        progress.advance(2)
        assert two.wait(600), "fewer than two progress lines"  # a bound for a dead timer, not a duration
        progress.close()
    finally:
        logger.removeHandler(handler)
        logger.setLevel(level)
    assert len(lines) >= 2  # several beats while nothing finished
    assert all(line.startswith("progress: 2/8 runs, ") and "ETA" in line for line in lines)
