"""Benchmark of the closed loop: the numpy reference, the compiled engine and a pyit2fls loop.

1. One run of case 3 (IT2 approximator + IAIT2F controller, delay and backlash, 20 s at
   dt = 0.01: 2,000 RK4 steps of 4 stages) in this process after warm-up:
   it2exp.sim.simulate against it2exp.compiled.simulate_compiled (median ms, ratio).
   Goal: compiled <= 100 ms. Also the same run as one of a block of 64 (64 copies of seed 0
   in one simulate_compiled call: the engine's 64-lane width), per run.
2. 1,000 such runs (seeds 0..999) as it2exp-run computes them: batches of `batch_size`
   seeds (runner.batches) sent to a spawned ProcessPoolExecutor of 2 workers running
   runner._run_batch_worker (experiment.run_batch with sim.engine=numba: metrics and full
   traces), every result kept in this process. runs/s over the wall clock (worker start-up
   included), and over the workers' CPU time (what 2 otherwise idle cores would give: the
   machine is shared); peak memory = the workers' peak RSS, summed, plus this process's RSS
   while it holds the results. Goals: >= 200 runs/s and <= 2 GiB.
3. The run of 1 with pyit2fls's KM_algorithm as the type reducer: the reference loop (one
   run: a per-step Python loop) with an approximator that calls KM_algorithm for every
   output at every stage and takes xi_l, xi_r from the corners its y_l, y_r imply (f_upper
   where theta_l <= y_l, resp. theta_r >= y_r). Ratio to the compiled engine, and the
   largest difference of every trace from the compiled run (goal: <= 1e-9 relative).

The machine is shared: the load average is printed before and after, and the figures are
medians over repeats. Run standalone: .venv/bin/python benchmarks/bench_closed_loop.py;
benchmarks/run_all.py calls main().
"""
from __future__ import annotations

import concurrent.futures as cf
import dataclasses
import multiprocessing
import os
import resource
import time

import numpy as np
import psutil
from omegaconf import OmegaConf

from it2exp.compiled import simulate_compiled
from it2exp.compose import compose
from it2exp.experiment import _scenario, design
from it2exp.runner import _run_batch_worker, batches
from it2exp.sim import Result, simulate
from timing import load_line, median_seconds

CASE3 = ["experiment=case3", "approximator=it2", "controller=iait2f", "sim.horizon=20", "sim.dt=0.01"]
N_RUNS, N_WORKERS, BLOCK = 1000, 2, 64
NUMPY_REPEATS, COMPILED_REPEATS = 3, 7
SINGLE_GOAL_MS, RATE_GOAL, MEMORY_GOAL_GIB, AGREE_TOL = 100.0, 200.0, 2.0, 1e-9


def _single_run():
    """(plant, controller, scenario, settings, x0, x_hat0, Theta0) of seed 0, as run_batch builds them."""
    cfg = compose(CASE3)
    d = design(cfg)
    scenario, x0, x_hat0, plant = _scenario(cfg, d, [0])
    return plant, d.controller, scenario, d.settings, x0, x_hat0, d.Theta0[None].copy()


def _relative_difference(a: Result, b: Result) -> float:
    """Largest |a − b| over every dataset, relative to the dataset's largest |a|."""
    worst = 0.0
    for field in dataclasses.fields(Result):
        x, y = np.asarray(getattr(a, field.name), dtype=float), np.asarray(getattr(b, field.name), dtype=float)
        scale = np.nanmax(np.abs(x), initial=0.0)
        worst = max(worst, np.nanmax(np.abs(x - y), initial=0.0) / (scale or 1.0))
    return float(worst)


def _block_of(args, count):
    """The arguments of `count` copies of the run of `args` (one batch)."""
    plant, controller, scenario, settings, x0, x_hat0, Theta0 = args
    copies = lambda a: np.repeat(a, count, axis=0)  # noqa: E731
    return plant, controller, scenario, settings, copies(x0), copies(x_hat0), copies(Theta0)


def _bench_single(args):
    block = _block_of(args, BLOCK)
    start = time.perf_counter()
    simulate_compiled(*args)  # warm-up: compile the kernels, or load them from numba's cache
    simulate_compiled(*block)
    warm_up = time.perf_counter() - start
    compiled = simulate_compiled(*args)
    numpy_s = median_seconds(lambda: simulate(*args), NUMPY_REPEATS)
    compiled_s = median_seconds(lambda: simulate_compiled(*args), COMPILED_REPEATS)
    block_s = median_seconds(lambda: simulate_compiled(*block), 3) / BLOCK
    difference = _relative_difference(simulate(*args), compiled)
    met = "met" if 1e3 * compiled_s <= SINGLE_GOAL_MS else "NOT met"
    print("\n1. One run of case 3 (it2 + iait2f, 2,000 RK4 steps), in process after warm-up")
    print(f"  numpy reference  {1e3 * numpy_s:10.1f} ms  (median of {NUMPY_REPEATS})")
    print(f"  compiled         {1e3 * compiled_s:10.1f} ms  (median of {COMPILED_REPEATS})   "
          f"goal <= {SINGLE_GOAL_MS:g} ms: {met}")
    print(f"  ratio numpy / compiled {numpy_s / compiled_s:,.0f}x;  max relative difference {difference:.1e}")
    print(f"  in a block of {BLOCK} (the {BLOCK}-lane width) {1e3 * block_s:6.1f} ms a run (median of 3), "
          f"{compiled_s / block_s:.2f}x the run alone")
    print(f"  first compiled calls (numba compile, or cache load; both widths): {warm_up:.1f} s")
    return {"numpy_ms": 1e3 * numpy_s, "compiled_ms": 1e3 * compiled_s, "ratio": numpy_s / compiled_s,
            "block_ms_per_run": 1e3 * block_s, "max_relative_difference": difference, "warm_up_s": warm_up}, compiled


def _measured_batch(container, seeds):
    """runner's worker, plus this worker's pid, peak RSS (bytes) and CPU seconds so far."""
    results = _run_batch_worker(container, seeds)
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return results, os.getpid(), usage.ru_maxrss * 1024, usage.ru_utime + usage.ru_stime


def _bench_batch():
    cfg = compose(CASE3 + ["sim.engine=numba"])
    container = OmegaConf.to_container(cfg, resolve=True)
    work = batches(list(range(N_RUNS)), int(cfg.batch_size))
    peaks, cpu, results = {}, {}, []
    start = time.perf_counter()
    with cf.ProcessPoolExecutor(N_WORKERS, mp_context=multiprocessing.get_context("spawn")) as pool:
        for future in cf.as_completed([pool.submit(_measured_batch, container, batch) for batch in work]):
            batch_results, pid, peak, cpu_s = future.result()
            results.extend(batch_results)
            peaks[pid], cpu[pid] = max(peaks.get(pid, 0), peak), max(cpu.get(pid, 0.0), cpu_s)
    seconds = time.perf_counter() - start
    assert sorted(r["seed"] for r in results) == list(range(N_RUNS))
    held = psutil.Process().memory_info().rss
    memory_gib = (sum(peaks.values()) + held) / 2**30
    rate, cpu_rate = N_RUNS / seconds, N_WORKERS * N_RUNS / sum(cpu.values())
    diverged = sum(r["status"] != "ok" for r in results)
    print(f"\n2. {N_RUNS:,} runs of case 3 (seeds 0..{N_RUNS - 1}), batches of {cfg.batch_size} on "
          f"{N_WORKERS} spawned workers, sim.engine=numba, metrics and full traces kept ({diverged} diverged)")
    print(f"  wall clock {seconds:.1f} s = {rate:.0f} runs/s   goal >= {RATE_GOAL:g}: "
          f"{'met' if rate >= RATE_GOAL else 'NOT met'}")
    print(f"  workers' CPU time {sum(cpu.values()):.1f} s (start-up included) = {cpu_rate:.0f} runs/s had the "
          f"{N_WORKERS} cores been ours (sharing still costs cache and SMT)   goal >= {RATE_GOAL:g}: "
          f"{'met' if cpu_rate >= RATE_GOAL else 'NOT met'}")
    print(f"  peak memory {memory_gib:.2f} GiB (workers' peaks {sum(peaks.values()) / 2**30:.2f} GiB over "
          f"{len(peaks)} processes + this process {held / 2**30:.2f} GiB holding the results)   goal <= "
          f"{MEMORY_GOAL_GIB:g} GiB: {'met' if memory_gib <= MEMORY_GOAL_GIB else 'NOT met'}")
    return {"seconds": seconds, "runs_per_s": rate, "runs_per_cpu_s": cpu_rate / N_WORKERS,
            "peak_memory_gib": memory_gib, "diverged": diverged}


class Pyit2flsApproximator:
    """An IT2Approximator whose type reduction is pyit2fls's KM_algorithm, one state and output
    at a time; the firing and (22)-(24) are the wrapped approximator's."""

    def __init__(self, approximator, km_algorithm):
        self.approximator, self.km_algorithm = approximator, km_algorithm
        self.weight = 0.5 if approximator.half else 1.0

    def evaluate_unchecked(self, x, theta):
        M = self.approximator.rules.n_rules
        f_lower, f_upper = self.approximator.rules._firing_interval(x)  # (17)-(19)
        xi = np.empty(theta.shape)
        for i in range(theta.shape[0]):
            for k in range(theta.shape[1]):
                theta_l, theta_r = theta[i, k, :M], theta[i, k, M:]
                y_l, y_r = self.km_algorithm(np.stack([theta_l, theta_r, f_lower[i], f_upper[i]], axis=-1))
                corner_l = np.where(theta_l <= y_l, f_upper[i], f_lower[i])  # the corner attaining y_l (20)
                corner_r = np.where(theta_r >= y_r, f_upper[i], f_lower[i])  # and y_r (21)
                xi[i, k] = np.concatenate([corner_l / corner_l.sum(), corner_r / corner_r.sum()])  # (22)-(23)
        return self.weight * (theta * xi).sum(axis=-1), self.weight * xi  # (24)


def _bench_pyit2fls(args, compiled):
    try:
        from pyit2fls import KM_algorithm
    except ImportError:
        print("\n3. pyit2fls is not installed: skipped")
        return None
    plant, controller, *rest = args
    peer = dataclasses.replace(controller, approximator=Pyit2flsApproximator(controller.approximator, KM_algorithm))
    start = time.perf_counter()
    result = simulate(plant, peer, *rest)
    seconds = time.perf_counter() - start
    compiled_s = median_seconds(lambda: simulate_compiled(*args), COMPILED_REPEATS)
    difference = _relative_difference(result, compiled)
    print("\n3. The run of 1 by the reference loop with pyit2fls.KM_algorithm as the type reducer (1 run)")
    print(f"  pyit2fls loop {seconds:8.1f} s;  compiled {1e3 * compiled_s:.1f} ms;  ours {seconds / compiled_s:,.0f}x faster")
    print(f"  same trajectory: max relative difference {difference:.1e}   goal <= {AGREE_TOL:g}: "
          f"{'met' if difference <= AGREE_TOL else 'NOT met'}")
    return {"pyit2fls_s": seconds, "ratio": seconds / compiled_s, "max_relative_difference": difference}


def main():
    """Run the three benchmarks, print the figures and return them as a dict."""
    print(load_line())
    start = time.perf_counter()
    args = _single_run()
    single, compiled = _bench_single(args)
    batch = _bench_batch()
    peer = _bench_pyit2fls(args, compiled)
    print("\nload average (1, 5, 15 min): %.2f %.2f %.2f; benchmark took %.0f s"
          % (*os.getloadavg(), time.perf_counter() - start))
    return {"single": single, "batch": batch, "pyit2fls": peer}


if __name__ == "__main__":
    main()
