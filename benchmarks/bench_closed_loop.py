"""Benchmark of the closed loop: the numpy reference, the compiled engine and a pyit2fls loop.

1. One run of case 3 (IT2 approximator + IAIT2F controller, delay and backlash, 20 s at
   dt = 0.01: 2,000 RK4 steps of 4 stages) in this process after warm-up:
   it2exp.sim.simulate against it2exp.compiled.simulate_compiled (median ms, ratio).
   Goal: compiled <= 100 ms. Also the same run as one of a block of 64 (64 copies of seed 0
   in one simulate_compiled call: the engine's 64-lane width), per run.
2. 1,000 such runs (seeds 0..999) as it2exp-run computes them, in a fresh process:
   batches of `batch_size` seeds (runner.batches) through runner.simulate_batches with
   n_jobs = 2, i.e. on 2 threads (the compiled kernels release the GIL), metrics and full
   traces, every result kept. runs/s over the wall clock (the kernels' first load from
   numba's cache included) and over the CPU time, of the median of 3 such jobs (each
   job's rate printed too); then the same job again in each process, warm (the kernels
   loaded: the engine's throughput without numba's start-up); peak memory = the largest
   of the jobs' processes' peak RSS (before the warm job).
   Goals: >= 200 runs/s and <= 2 GiB. Baseline in the same run: the same batches on 2
   spawned worker processes (the runner's path before threads; still the numpy engine's).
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
from omegaconf import OmegaConf

from it2exp.compiled import simulate_compiled
from it2exp.compiled._target import vector_width
from it2exp.compose import compose
from it2exp.experiment import _scenario, design
from it2exp.runner import _run_batch_worker, batches
from it2exp.sim import Result, simulate
from timing import load_line, median_seconds

CASE3 = ["experiment=case3", "approximator=it2", "controller=iait2f", "sim.horizon=20", "sim.dt=0.01"]
N_RUNS, N_WORKERS, BLOCK, JOB_REPEATS = 1000, 2, 64, 3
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


def _peak_rss():
    """This process's peak resident memory in bytes: VmHWM of /proc/self/status, which starts
    anew at exec. (ru_maxrss does not: a spawned child inherits the peak of the parent it was
    forked from, e.g. one that had just compiled the kernels, several GiB.)"""
    with open("/proc/self/status") as status:
        kib = next(int(line.split()[1]) for line in status if line.startswith("VmHWM:"))
    return kib * 1024


def _batch_job(mode, report):
    """In a fresh spawned process: the 1,000 runs as it2exp-run computes them, timed from the
    first batch submitted to the last result held (imports and config outside the timer;
    the kernels' first load, from numba's cache, inside). mode "threads": runner.simulate_
    batches (the compiled engine's path: threads of this process); "processes": the same
    batches on a spawned ProcessPoolExecutor of runner._run_batch_worker, the runner's path
    for the numpy reference. Reports seconds, CPU seconds (this process and its workers),
    this process's peak RSS (the threads' job holds everything) and the results' seeds.
    Threads only: then the same job again in this process, warm (its seconds: "warm")."""
    from it2exp.runner import simulate_batches

    cfg = compose(CASE3 + ["sim.engine=numba"])
    container = OmegaConf.to_container(cfg, resolve=True)
    work = batches(list(range(N_RUNS)), int(cfg.batch_size))
    results = []
    start = time.perf_counter()
    if mode == "threads":
        for _, batch_results in simulate_batches(cfg, work, N_WORKERS):
            results.extend(batch_results)
    else:
        context = multiprocessing.get_context("spawn")
        with cf.ProcessPoolExecutor(N_WORKERS, mp_context=context) as pool:
            for future in cf.as_completed([pool.submit(_run_batch_worker, container, batch) for batch in work]):
                results.extend(future.result())
    seconds = time.perf_counter() - start
    own, children = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime
    figures = {"seconds": seconds, "cpu": cpu, "peak": _peak_rss(), "cfg_batch": int(cfg.batch_size),
               "seeds": sorted(r["seed"] for r in results), "diverged": sum(r["status"] != "ok" for r in results)}
    if mode == "threads":
        del results  # the warm job holds its own results, as the first did
        start = time.perf_counter()
        seeds = [r["seed"] for _, batch_results in simulate_batches(cfg, work, N_WORKERS) for r in batch_results]
        figures["warm"] = time.perf_counter() - start
        assert sorted(seeds) == figures["seeds"], "the warm job lost or duplicated runs"
    report.put(figures)


def _timed_job(mode):
    context = multiprocessing.get_context("spawn")
    report = context.Queue()
    process = context.Process(target=_batch_job, args=(mode, report))
    process.start()
    figures = report.get()
    process.join()
    assert figures["seeds"] == list(range(N_RUNS)), "the job lost or duplicated runs"
    return figures


def _bench_batch():
    jobs = [_timed_job("threads") for _ in range(JOB_REPEATS)]
    threads = sorted(jobs, key=lambda job: job["seconds"])[JOB_REPEATS // 2]  # the median job
    processes = _timed_job("processes")
    rate, cpu_rate = N_RUNS / threads["seconds"], N_RUNS / threads["cpu"] * N_WORKERS
    memory_gib = max(job["peak"] for job in jobs) / 2**30
    each = [job["seconds"] for job in jobs]
    warm_each = [job["warm"] for job in jobs]
    warm = sorted(warm_each)[JOB_REPEATS // 2]
    print(f"\n2. {N_RUNS:,} runs of case 3 (seeds 0..{N_RUNS - 1}), batches of {threads['cfg_batch']} on "
          f"{N_WORKERS} workers, sim.engine=numba, metrics and full traces kept ({threads['diverged']} diverged)")
    print(f"  runner (threads, a fresh process, the kernels' cache load included)  wall clock "
          f"{threads['seconds']:.1f} s = {rate:.0f} runs/s (median of {JOB_REPEATS} jobs: "
          f"{', '.join(f'{N_RUNS / seconds:.0f}' for seconds in each)})   "
          f"goal >= {RATE_GOAL:g}: {'met' if rate >= RATE_GOAL else 'NOT met'}")
    print(f"  the same job again in each process, warm (kernels loaded): median {warm:.1f} s = {N_RUNS / warm:.0f} runs/s "
          f"({', '.join(f'{N_RUNS / seconds:.0f}' for seconds in warm_each)})")
    print(f"  its CPU time {threads['cpu']:.1f} s (imports included) = {cpu_rate:.0f} runs/s had the {N_WORKERS} "
          f"cores been ours (the machine is shared)")
    print(f"  baseline, the same batches on {N_WORKERS} spawned worker processes: {processes['seconds']:.1f} s = "
          f"{N_RUNS / processes['seconds']:.0f} runs/s; threads / processes {processes['seconds'] / threads['seconds']:.2f}x")
    print(f"  peak memory {memory_gib:.2f} GiB (the largest of the jobs' processes, each holding every result)   goal <= "
          f"{MEMORY_GOAL_GIB:g} GiB: {'met' if memory_gib <= MEMORY_GOAL_GIB else 'NOT met'}")
    return {"seconds": threads["seconds"], "runs_per_s": rate, "runs_per_s_each": [N_RUNS / seconds for seconds in each],
            "warm_runs_per_s": N_RUNS / warm, "runs_per_cpu_s": cpu_rate / N_WORKERS,
            "processes_seconds": processes["seconds"], "peak_memory_gib": memory_gib, "diverged": threads["diverged"]}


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
    print(f"kernels compiled for {vector_width()}")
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
