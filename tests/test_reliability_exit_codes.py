"""One line and the exit code (issue 27.13, 27.14): the inputs that gave 20-60-line
tracebacks, each now `error: <key>: ...`, exit 2, no directory; and the exit-code table,
the same in `--help` and the README, every row produced by a command here.

The mechanisms closed: an exception in Hydra's callback (Hydra prints it as a warning and
runs the job; `runner.Preflight` lets none escape), a config Hydra cannot compose
(`runner._run_and_report`), values that passed validation and failed later (x(0), the
delay's history, the disturbance bank: checked in preflight).
"""
from __future__ import annotations

import re
import signal
import subprocess
from concurrent.futures import ThreadPoolExecutor

import pytest

from conftest import CLI, REPO, TINY, cli_environment, run_cli
from flush_hook import FlushHook

pytestmark = pytest.mark.slow  # the CLI in subprocesses, as `slow` means (make test-fast leaves them out)

# (name, overrides, environment, key) of inputs refused before any work
REFUSED = [
    ("sim=null", ["sim=null"], {}, "sim"),
    ("plant=null", ["plant=null"], {}, "plant"),
    ("~plant", ["~plant"], {}, "plant.x0"),
    ("yaml-tab", ["--config-dir", "{case}/conf", "experiment=tabbed"], {}, "{case}/conf/experiment/tabbed.yaml"),
    ("long-dir", ["hydra.run.dir={case}/" + "d" * 300], {}, "hydra.run.dir"),
    ("oc.env", ["name=${oc.env:IT2EXP_UNSET}"], {}, "name"),
    ("delay.tau", ["delay=constant", "delay.tau=1e9"], {}, "delay.tau"),
    ("delay.amplitude", ["delay=paper", "delay.amplitude=1e9"], {}, "delay.amplitude"),
    ("n_components", ["disturbance=sinusoids", "disturbance.n_components=10000000000"], {},
     "disturbance.n_components"),
    ("omega", ["reference.omega=[1e308,1]"], {}, "reference.omega"),
    # not in the issue
    ("run-dir-oc.env", ["hydra.run.dir=${oc.env:IT2EXP_UNSET}"], {}, "hydra.run.dir"),
    ("controller=null", ["controller=null"], {}, "controller"),
    ("seeds-oc.env", ["seeds=${oc.env:IT2EXP_UNSET}"], {}, "seeds"),
    ("yaml-bracket", ["--config-dir", "{case}/conf", "experiment=bracket"], {}, "{case}/conf/experiment/bracket.yaml"),
    ("sweep-dir-oc.env", ["-m", "approximator=it2,type1", "hydra.sweep.dir=${oc.env:IT2EXP_UNSET}"], {},
     "hydra.sweep.dir"),
    # the failing interpolation is in the override the directory reads, which is named
    ("name-read-by-run-dir", ["name=${oc.decode:'[1,'}", "hydra.run.dir={case}/out/${name}"], {}, "name"),
    ("name-read-by-sweep-dir", ["-m", "approximator=it2,type1", "name=${oc.env:IT2EXP_UNSET}",
                                "hydra.sweep.dir={case}/sw/${name}"], {}, "name"),
]


@pytest.fixture(scope="module")
def refused(tmp_path_factory):
    base = tmp_path_factory.mktemp("refused")
    calls = {}
    for name, overrides, env, key in REFUSED:
        case = base / re.sub(r"\W", "_", name)
        (case / "conf" / "experiment").mkdir(parents=True)
        (case / "conf" / "experiment" / "tabbed.yaml").write_text("name: tabbed\nsim:\n\thorizon: 1.0\n")
        (case / "conf" / "experiment" / "bracket.yaml").write_text("name: bracket\nsim: {horizon: 1.0\n")
        args = [a.replace("{case}", str(case)) for a in overrides]
        if not any(a.startswith("hydra.run.dir=") for a in args):
            args.append(f"hydra.run.dir={case / 'out'}")
        calls[name] = (case, key.replace("{case}", str(case)), [*args, *TINY])
    with ThreadPoolExecutor(max_workers=4) as pool:
        procs = dict(zip(calls, pool.map(lambda c: run_cli(*c[2], cwd=c[0]), calls.values())))
    return {name: (calls[name][0], calls[name][1], procs[name]) for name in calls}


@pytest.mark.parametrize("name", [r[0] for r in REFUSED])
def test_refused_in_one_line_exit_2_nothing_written(refused, name):
    case, key, proc = refused[name]
    assert proc.returncode == 2, (proc.returncode, proc.stderr)
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: {key}: "), proc.stderr
    left = sorted(str(p.relative_to(case)) for p in case.rglob("*") if not str(p.relative_to(case)).startswith("conf"))
    assert left == [], left  # no run directory, no sweep directory


# ----- the table -----------------------------------------------------------------------
def _help_rows() -> dict[str, str]:
    text = run_cli("--help").stdout
    block = text.split("Exit codes:", 1)[1].split("\nUse --hydra-help", 1)[0]
    rows, code = {}, None
    for line in block.splitlines():
        match = re.match(r"\s+(\d+(?:\+N)?|128\+N)\s+(.*)", line)
        if match and re.match(r"\s{2,6}\S", line):
            code = match.group(1)
            rows[code] = match.group(2)
        elif code and line.strip():
            rows[code] += " " + line.strip()
    return {k: " ".join(v.split()) for k, v in rows.items()}


def _readme_rows() -> dict[str, str]:
    text = (REPO / "README.md").read_text()
    table = text.split("| code | meaning |", 1)[1].split("\n\n", 1)[0]
    rows = {}
    for line in table.strip().splitlines()[1:]:
        code, meaning = [c.strip() for c in line.strip("|").split("|", 1)]
        rows[code] = " ".join(meaning.replace("`", "").split())
    return rows


def test_the_exit_code_table_is_the_same_in_help_and_readme():
    assert _help_rows() == _readme_rows()
    assert set(_help_rows()) == {"0", "1", "2", "128+N"}


RAISE_IN_THE_JOB = """
import sys
import it2exp.experiment as experiment
def fail(*args, **kwargs):
    raise RuntimeError("an unexpected error in the job")
experiment.run_batch = fail
import it2exp.runner as runner
sys.argv = ["it2exp-run", *sys.argv[1:]]
runner.main()
"""


def _raising(*args) -> subprocess.CompletedProcess:
    return subprocess.run([str(CLI.with_name("python")), "-c", RAISE_IN_THE_JOB, *map(str, args)],
                          env=cli_environment(), capture_output=True, text=True, timeout=600)


def test_row_0_done(small_run):
    """`it2exp-run ...` into a finished directory of the same config: exit 0, nothing to do."""
    proc = run_cli("experiment=case3", "approximator=it2", "controller=iait2f", "seeds=2", *TINY,
                   f"hydra.run.dir={small_run}")
    assert proc.returncode == 0 and "already complete" in proc.stdout, proc.stderr


def test_row_1_a_fault_in_a_job(tmp_path):
    """An unexpected error in a single job, and in a multirun job: exit 1 (Hydra's report of
    the error). The full disk of this row: tests/test_reliability_faults.py."""
    single = _raising(*TINY, f"hydra.run.dir={tmp_path / 'run'}")
    assert single.returncode == 1 and "RuntimeError: an unexpected error in the job" in single.stderr
    sweep = _raising("-m", "approximator=it2,type1", *TINY, f"hydra.sweep.dir={tmp_path / 'sw'}")
    assert sweep.returncode == 1 and "RuntimeError: an unexpected error in the job" in sweep.stderr


@pytest.mark.parametrize("args,key", [
    (["plant=nope"], "plant"),  # a config that does not compose
    (["sim.dt=0"], "sim.dt"),  # one that fails a check
    (["hydra.run.dir=/proc/x"], "hydra.run.dir"),  # a refused directory
], ids=["composition", "check", "directory"])
def test_row_2_bad_input(tmp_path, args, key):
    args = [*args, f"hydra.run.dir={tmp_path / 'out'}"] if not args[0].startswith("hydra.run.dir") else args
    proc = run_cli(*TINY, *args)
    assert proc.returncode == 2
    line, = proc.stderr.strip().splitlines()
    assert line.startswith(f"error: {key}: ")
    assert not (tmp_path / "out").exists()


def test_the_proc_message_says_not_writable():
    """`hydra.run.dir=/proc/x` (27.15): not writable, not a free-space figure."""
    line, = run_cli(*TINY, "hydra.run.dir=/proc/x").stderr.strip().splitlines()
    assert line == ("error: hydra.run.dir: must be a writable directory; /proc/x cannot be created: "
                    "no file can be written in /proc (No such file or directory)")


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_row_128_plus_n_interrupted(tmp_path, sig):
    """A job held after its first flush, then signalled: exit 128+N, complete runs kept."""
    hook = FlushHook(tmp_path, cli_environment())
    out = tmp_path / "run"
    job = subprocess.Popen([str(CLI), *TINY, "seeds=3", "batch_size=1", f"hydra.run.dir={out}"], env=hook.env,
                           stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        hook.wait(1, job)
        job.send_signal(sig)
        _, err = job.communicate(timeout=600)
    finally:
        if job.poll() is None:
            job.kill()
    assert job.returncode == 128 + sig
    assert err.strip() == (f"interrupted ({signal.Signals(sig).name}): the complete runs are kept in "
                           f"{out / 'traces.h5.tmp'}; rerun the same command to resume")
