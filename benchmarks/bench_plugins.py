"""Speed and cost of plants and controllers as plug-ins (issue 26): this tree against today's
engine, the one before the plug-ins (commit TODAY_COMMIT), side by side in the same run.

Today's engine runs from a worktree of TODAY_COMMIT kept in the user's cache directory
(created on first use, outside the repository, so its numba cache stays warm between runs)
with this venv: the dependencies are the same, and PYTHONPATH puts that tree's `it2exp`
before the editable install. Each figure is a fresh process:

1. cold `make reproduce` on a fresh clone: `git clone` of the commit, empty kernel and numba
   cache directories, `make install` and then `make reproduce`, each timed. Minutes of work,
   so only with IT2EXP_BENCH_COLD=1; otherwise the row says so.
2. first compile of a user's new plant: examples/my_study's Duffing oscillator (outside the
   package) run once by it2exp-run with an empty $IT2EXP_KERNEL_DIR and $NUMBA_CACHE_DIR, so
   the whole loop compiles, not only the plant's kernel. Today's engine refuses a plant
   outside the package; its column is the same command on case 3 (the arm), as a reference.
3. the second run of the same plant: it2exp-run again with those caches, the seconds to its
   first flushed run (start-up, preflight, kernel load, the run) and of the whole process.
4. warm 1,000-run case-3 throughput: `it2exp-run experiment=case3 seeds=1000
   perturbation=small` into a fresh directory, caches warm, median of 3, the two engines
   alternated so that both see the same moments of a shared machine; and the engine alone
   (engine_probe.py `job`: runner.simulate_batches on 2 workers, no files).
5. one case-3 run alone (engine_probe.py `single`, median of 5 inside the probe).

The table goes to benchmarks/RESULTS.md, between this benchmark's markers; the other
benchmarks' sections are kept.
"""
from __future__ import annotations

import os
import platform
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from bench_closed_loop import _cpu, probe
from timing import load_line

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
TODAY_COMMIT = "fbafb77"  # "today's engine": main before plants and controllers became plug-ins
TODAY = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "it2exp" / "bench" / f"today-{TODAY_COMMIT}"
STUDY = REPO / "examples" / "my_study"
RESULTS = HERE / "RESULTS.md"
BEGIN, END = "<!-- bench_plugins: begin -->", "<!-- bench_plugins: end -->"
COLD_ENV = "IT2EXP_BENCH_COLD"
REPEATS = 3
# issue 26, "Speed and cost"
REPRODUCE_GOAL_S, COMPILE_GOAL_S, START_GOAL_S, RATIO_GOAL, SINGLE_GOAL_MS = 120, 60, 3, 0.9, 45
CASE3 = ("experiment=case3",)
DUFFING = ("--config-dir", str(STUDY), "plant=duffing")
JOB = ("experiment=case3", "seeds=1000", "perturbation=small")
FLUSHED = re.compile(r"flushed \d+/\d+ runs")


def today_tree() -> Path:
    if not (TODAY / "it2exp").is_dir():
        TODAY.parent.mkdir(parents=True, exist_ok=True)
        subprocess.run(["git", "-C", str(REPO), "worktree", "add", "--detach", str(TODAY), TODAY_COMMIT],
                       check=True, capture_output=True)
    return TODAY


def _env(tree: Path | None, caches: Path | None = None, extra_path: Path | None = None) -> dict:
    """The environment of a process running `tree`'s it2exp (None: the one its venv installs);
    `caches`: empty kernel and numba cache directories below it (else the default, warm ones)."""
    env = dict(os.environ)
    for key in ("NUMBA_CACHE_DIR", "IT2EXP_KERNEL_DIR", "PYTHONPATH", "MAKEFLAGS", "MAKELEVEL"):
        env.pop(key, None)
    if tree is not None:
        env["PYTHONPATH"] = os.pathsep.join(str(p) for p in (tree, extra_path) if p)
    if caches is not None:
        env["NUMBA_CACHE_DIR"], env["IT2EXP_KERNEL_DIR"] = str(caches / "numba"), str(caches / "kernels")
    return env


def run_cli(tree: Path, args, caches: Path | None = None, extra_path: Path | None = None) -> dict:
    """One `it2exp-run ARGS` process of `tree`'s code into a fresh directory: wall seconds of
    the whole process and to its first flushed run (the runner's progress line)."""
    with tempfile.TemporaryDirectory() as out:
        started = time.perf_counter()
        proc = subprocess.Popen([sys.executable, "-m", "it2exp.runner", *args, f"hydra.run.dir={out}/run"],
                                cwd=tree, env=_env(tree, caches, extra_path), stdout=subprocess.PIPE,
                                stderr=subprocess.STDOUT, text=True)
        first, lines = None, []
        for line in proc.stdout:
            lines.append(line)
            if first is None and FLUSHED.search(line):
                first = time.perf_counter() - started
        if proc.wait() != 0:
            raise RuntimeError(f"it2exp-run {' '.join(args)} in {tree} failed:\n{''.join(lines[-20:])}")
        return {"wall_s": time.perf_counter() - started, "first_run_s": first}


def first_and_second(tree: Path, args, extra_path: Path | None = None) -> tuple[dict, list[dict]]:
    """The first it2exp-run of `args` with empty caches, then REPEATS more with those caches."""
    with tempfile.TemporaryDirectory() as caches:
        cold = run_cli(tree, args, Path(caches), extra_path)
        return cold, [run_cli(tree, args, Path(caches), extra_path) for _ in range(REPEATS)]


def cold_reproduce(commit: str) -> dict:
    """`make install` then `make reproduce` on a fresh clone of `commit`, empty caches (seconds)."""
    with tempfile.TemporaryDirectory() as tmp:
        clone, env = Path(tmp) / "clone", _env(None, Path(tmp))
        subprocess.run(["git", "clone", "--quiet", "--no-checkout", str(REPO), str(clone)], check=True)
        subprocess.run(["git", "-C", str(clone), "checkout", "--quiet", commit], check=True)
        seconds = {}
        for target in ("install", "reproduce"):
            started = time.perf_counter()
            done = subprocess.run(["make", target], cwd=clone, env=env, capture_output=True, text=True)
            if done.returncode != 0:
                raise RuntimeError(f"make {target} at {commit} failed:\n{done.stderr[-2000:]}")
            seconds[target] = time.perf_counter() - started
            print(f"make {target} on a fresh clone of {commit}: {seconds[target]:.0f} s", flush=True)
        return seconds


def _median(values) -> float:
    return statistics.median(values)


def _each(values, fmt="{:.1f}") -> str:
    return ", ".join(fmt.format(v) for v in values)


def _verdict(ok: bool) -> str:
    return "met" if ok else "NOT met"


def _commit(ref: str) -> str:
    return subprocess.run(["git", "-C", str(REPO), "rev-parse", "--short", ref], check=True,
                          capture_output=True, text=True).stdout.strip()


class Rows(list):
    """The table's rows, each printed as it comes (a stopped run still shows what it measured)."""

    def append(self, row):
        print(" | ".join(row), flush=True)
        super().append(row)

    def insert(self, index, row):
        print(" | ".join(row), flush=True)
        super().insert(index, row)


def measure() -> list[tuple[str, str, str, str, str]]:
    """Rows (what, target, this tree, today's, note), each printed as it is measured."""
    today, rows = today_tree(), Rows()
    ours_cold, ours_warm = first_and_second(REPO, DUFFING, STUDY)
    today_cold, today_warm = first_and_second(today, CASE3)
    rows.append(("first compile of a user's new plant (s)", f"<= {COMPILE_GOAL_S} s", f"{ours_cold['wall_s']:.1f}",
                 f"{today_cold['wall_s']:.1f}",
                 "it2exp-run of examples/my_study's Duffing plant, one run, empty kernel and numba caches (the whole "
                 "loop compiles); today's refuses a plant outside the package, its figure is case 3's; "
                 f"{_verdict(ours_cold['wall_s'] <= COMPILE_GOAL_S)}"))
    ours_start = _median(r["first_run_s"] for r in ours_warm)
    rows.append(("the second run of the same plant: to its first run (s, median of 3)", f"<= {START_GOAL_S} s",
                 f"{ours_start:.2f}", f"{_median(r['first_run_s'] for r in today_warm):.2f}",
                 f"to the runner's first `flushed` line; this tree {_each((r['first_run_s'] for r in ours_warm), '{:.2f}')};"
                 f" the whole process {_each(r['wall_s'] for r in ours_warm)} (today's "
                 f"{_each(r['wall_s'] for r in today_warm)}); {_verdict(ours_start <= START_GOAL_S)}"))
    probe(REPO, "compile"), probe(today, "compile")  # the default caches warm for case 3
    ours_cli, today_cli, ours_jobs, today_jobs = [], [], [], []
    for _ in range(REPEATS):  # alternated
        ours_cli.append(run_cli(REPO, JOB)["wall_s"])
        today_cli.append(run_cli(today, JOB)["wall_s"])
    for _ in range(REPEATS):
        ours_jobs.append(probe(REPO, "job")["runs_per_s"])
        today_jobs.append(probe(today, "job")["runs_per_s"])
    ours_rate, today_rate = 1000 / _median(ours_cli), 1000 / _median(today_cli)
    rows.append(("warm 1,000-run case-3 throughput, it2exp-run (runs/s, median of 3)", f">= {RATIO_GOAL}x today's",
                 f"{ours_rate:.0f}", f"{today_rate:.0f}",
                 f"`it2exp-run {' '.join(JOB)}`, whole process; wall s this tree {_each(ours_cli)}, today's "
                 f"{_each(today_cli)}; ratio {ours_rate / today_rate:.2f}x, {_verdict(ours_rate >= RATIO_GOAL * today_rate)}"))
    ratio = _median(ours_jobs) / _median(today_jobs)
    rows.append(("warm 1,000-run case-3 throughput, engine alone (runs/s, median of 3)", f">= {RATIO_GOAL}x today's",
                 f"{_median(ours_jobs):.0f}", f"{_median(today_jobs):.0f}",
                 f"engine_probe.py job; this tree {_each(ours_jobs, '{:.0f}')}, today's {_each(today_jobs, '{:.0f}')}; "
                 f"ratio {ratio:.2f}x, {_verdict(ratio >= RATIO_GOAL)}"))
    ours_single, today_single = probe(REPO, "single"), probe(today, "single")
    rows.append(("one case-3 run alone (ms)", f"<= {SINGLE_GOAL_MS} ms", f"{ours_single['single_ms']:.1f}",
                 f"{today_single['single_ms']:.1f}",
                 f"engine_probe.py single (median of 5); in a batch of 64: {ours_single['block_ms_per_run']:.2f} ms "
                 f"a run here, {today_single['block_ms_per_run']:.2f} today's; "
                 f"{_verdict(ours_single['single_ms'] <= SINGLE_GOAL_MS)}"))
    # the longest, last: the other rows stand if it is stopped
    if os.environ.get(COLD_ENV) == "1":
        ours_c, today_c = cold_reproduce(_commit("HEAD")), cold_reproduce(TODAY_COMMIT)
        total = lambda s: s["install"] + s["reproduce"]  # noqa: E731
        rows.insert(0, ("cold `make reproduce` on a fresh clone (s)", f"<= {REPRODUCE_GOAL_S} s",
                     f"{ours_c['reproduce']:.0f}", f"{today_c['reproduce']:.0f}",
                     f"`make reproduce` after `make install` (install {ours_c['install']:.0f} s here, "
                     f"{today_c['install']:.0f} s today's; with it {total(ours_c):.0f} s and {total(today_c):.0f} s); "
                     f"this tree = committed HEAD {_commit('HEAD')}; "
                     f"{_verdict(ours_c['reproduce'] <= REPRODUCE_GOAL_S)}"))
    else:
        rows.insert(0, ("cold `make reproduce` on a fresh clone (s)", f"<= {REPRODUCE_GOAL_S} s", "-", "-",
                     f"not measured: minutes of work, run with {COLD_ENV}=1"))
    return rows


def section(rows, load_before: str) -> str:
    lines = [BEGIN, f"## Plug-ins against today's engine ({time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())})", "",
             f"Written by `make bench` (benchmarks/bench_plugins.py; the cold `make reproduce` row with {COLD_ENV}=1). "
             f"CPU: {platform.processor() or _cpu()}, {os.cpu_count()} cores; at the start {load_before}, at the end "
             f"{load_line()} (a shared machine: other jobs ran alongside; this run at niceness {os.nice(0)}). "
             f"Today's engine = commit {TODAY_COMMIT} "
             "(before the plug-ins), run with the same venv.", "",
             "| what | target | this tree | today's | note |", "| :--- | :--- | ---: | ---: | :--- |"]
    lines += [f"| {' | '.join(row)} |" for row in rows]
    return "\n".join(lines + [END]) + "\n"


def write_section(text: str) -> None:
    """Replace this benchmark's section of RESULTS.md (or append it), keeping the others."""
    old = RESULTS.read_text() if RESULTS.exists() else ""
    if BEGIN in old and END in old:
        head, rest = old.split(BEGIN, 1)
        new = head + text.rstrip("\n") + rest.split(END, 1)[1]
    else:
        new = old.rstrip("\n") + ("\n\n" if old else "") + text
    RESULTS.write_text(new)


def main():
    before = load_line()
    print(before, flush=True)
    rows = measure()
    text = section(rows, before)
    print(text, flush=True)
    write_section(text)
    return {what: {"this tree": ours, "today": today} for what, _, ours, today, _ in rows}


if __name__ == "__main__":
    main()
