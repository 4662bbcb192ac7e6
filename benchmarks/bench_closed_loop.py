"""Benchmark of the closed loop: this tree's engine against the baseline engine, side by side.

The baseline is the hand-kept kernels the engine replaced (commit BASELINE_COMMIT, checked
out once into benchmarks/.baseline/, git-ignored, its numba cache kept there), run for the
benchmark only. Each figure comes from engine_probe.py in a fresh process, the two engines
alternated, on case 3 (20 s, dt = 0.01):

1. cold compile: the first run in a process with an empty numba cache (for the baseline
   only when its cache is empty, i.e. the first time; later runs print that figure with
   its date); and the cached start: the same with the cache in place.
2. one run alone (median of 5) and a run inside a batch of 64.
3. the 1,000-run job as it2exp-run computes it, three times each (median, each printed),
   with the engine's first load; its peak memory. Goal: >= 0.9x the baseline's rate
   (target 500 runs/s).
4. the whole `it2exp-run experiment=case3 seeds=1000` command, traces written (checksums,
   lock and all), three times each.

Every figure goes to benchmarks/RESULTS.md (date, CPU, cores), which this run rewrites.
"""
from __future__ import annotations

import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from timing import load_line

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
BASELINE_COMMIT = "21391f6"  # main before the loop was written once
BASELINE = HERE / ".baseline"
BASELINE_COLD = BASELINE / "cold_compile.json"
RESULTS = HERE / "RESULTS.md"
JOBS = 3
RATIO_GOAL, RATE_TARGET, SINGLE_GOAL_MS, COMPILE_GOAL_S = 0.9, 500, 20, 60


def _baseline_tree() -> Path:
    if not (BASELINE / "it2exp").is_dir():
        subprocess.run(["git", "-C", str(REPO), "worktree", "add", "--detach", str(BASELINE), BASELINE_COMMIT],
                       check=True, capture_output=True)
    return BASELINE


def probe(tree: Path, what: str, cache: str | None = None) -> dict:
    env = dict(os.environ, PYTHONPATH=str(tree))
    env.pop("NUMBA_CACHE_DIR", None)
    if cache:
        env["NUMBA_CACHE_DIR"] = cache
    out = subprocess.run([sys.executable, str(HERE / "engine_probe.py"), what], cwd=tree, env=env,
                         capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def cli_job(tree: Path, extra=()) -> float:
    """Wall seconds of `it2exp-run experiment=case3 seeds=1000` into a fresh directory, with
    `tree`'s code (its numba cache warm)."""
    env = dict(os.environ, PYTHONPATH=str(tree))
    env.pop("NUMBA_CACHE_DIR", None)
    with tempfile.TemporaryDirectory() as out:
        started = time.perf_counter()
        subprocess.run([sys.executable, "-m", "it2exp.runner", "experiment=case3", "seeds=1000", *extra,
                        f"hydra.run.dir={out}/run"], cwd=tree, env=env, capture_output=True, check=True)
        return time.perf_counter() - started


def _cold(tree: Path) -> float:
    with tempfile.TemporaryDirectory() as cache:
        return probe(tree, "compile", cache)["seconds"]


def _baseline_cold(tree: Path) -> tuple[float, str]:
    """The baseline's cold compile: measured when its cache is empty (the first run), else the
    figure of that first run."""
    if BASELINE_COLD.exists():
        stored = json.loads(BASELINE_COLD.read_text())
        return stored["seconds"], f"measured {stored['date']}"
    seconds = probe(tree, "compile")["seconds"]
    BASELINE_COLD.write_text(json.dumps({"seconds": seconds, "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())}))
    return seconds, "measured in this run"


def main():
    print(load_line())
    baseline = _baseline_tree()
    rows = {}
    base_cold, base_when = _baseline_cold(baseline)
    ours_cold = _cold(REPO)
    rows["cold compile (s)"] = (ours_cold, base_cold, f"goal <= {COMPILE_GOAL_S} s; baseline {base_when}")
    rows["cached start, to the first run (s)"] = (probe(REPO, "compile")["seconds"], probe(baseline, "compile")["seconds"], "")
    ours_single, base_single = probe(REPO, "single"), probe(baseline, "single")
    rows["one run alone (ms)"] = (ours_single["single_ms"], base_single["single_ms"], f"goal <= {SINGLE_GOAL_MS} ms")
    rows["a run in a batch of 64 (ms)"] = (ours_single["block_ms_per_run"], base_single["block_ms_per_run"], "")
    ours_jobs, base_jobs = [], []
    for _ in range(JOBS):  # alternated, so both see the same moments of a shared machine
        ours_jobs.append(probe(REPO, "job"))
        base_jobs.append(probe(baseline, "job"))
    ours_rate = statistics.median(j["runs_per_s"] for j in ours_jobs)
    base_rate = statistics.median(j["runs_per_s"] for j in base_jobs)
    each = lambda jobs: ", ".join(f"{j['runs_per_s']:.0f}" for j in jobs)  # noqa: E731
    ratio = ours_rate / base_rate
    rows["1,000-run job (runs/s, median of 3)"] = (
        ours_rate, base_rate, f"this tree {each(ours_jobs)}; baseline {each(base_jobs)}; ratio {ratio:.2f}x, goal >= "
        f"{RATIO_GOAL}x: {'met' if ratio >= RATIO_GOAL else 'NOT met'}; target {RATE_TARGET}")
    rows["peak memory of the job (GiB)"] = (max(j["peak_gib"] for j in ours_jobs), max(j["peak_gib"] for j in base_jobs), "")
    ours_cli, base_cli = [], []
    for _ in range(JOBS):
        ours_cli.append(cli_job(REPO))
        base_cli.append(cli_job(baseline, ["sim.engine=numba"]))
    ours_s, base_s = statistics.median(ours_cli), statistics.median(base_cli)
    rows["it2exp-run, 1,000 runs into traces.h5 (s, median of 3)"] = (
        ours_s, base_s, f"this tree {', '.join(f'{x:.1f}' for x in ours_cli)}; baseline "
        f"{', '.join(f'{x:.1f}' for x in base_cli)}; the whole command: start-up, lock, checksummed writes, "
        f"metrics.csv; ratio {base_s / ours_s:.2f}x")
    lines = [f"# Benchmark results ({time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())})", "",
             f"Written by `make bench` (benchmarks/bench_closed_loop.py). CPU: {platform.processor() or _cpu()}, "
             f"{os.cpu_count()} cores; {load_line()}. Case 3, 20 s at dt = 0.01; baseline = commit "
             f"{BASELINE_COMMIT} (the hand-kept kernels).", "",
             "| figure | this tree | baseline | note |", "| :--- | ---: | ---: | :--- |"]
    lines += [f"| {name} | {ours:.3g} | {base:.3g} | {note} |" for name, (ours, base, note) in rows.items()]
    text = "\n".join(lines) + "\n"
    print(text)
    RESULTS.write_text(text)
    return {name: {"ours": ours, "baseline": base} for name, (ours, base, _) in rows.items()}


def _cpu() -> str:
    with open("/proc/cpuinfo") as info:
        return next((line.split(":", 1)[1].strip() for line in info if line.startswith("model name")), "unknown")


if __name__ == "__main__":
    main()
