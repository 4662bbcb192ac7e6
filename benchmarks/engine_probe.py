"""One measurement of one engine, in its own process (benchmarks/bench_closed_loop.py runs it
with PYTHONPATH at the tree to measure: this one, or the baseline's worktree). Prints one
JSON line.

  compile  seconds to the end of the first simulated run (numba compile, or cache load)
  single   ms for one 20 s case-3 run alone (median of 5), and per run in a batch of 64
  job      the 1,000-run case-3 job as it2exp-run computes it (runner.simulate_batches on
           2 workers, every result held), timed from the first batch submitted, the engine's
           first load included; its peak memory (VmHWM)
"""
from __future__ import annotations

import json
import statistics
import sys
import time

START = time.perf_counter()

import it2exp.compiled as compiled  # noqa: E402
from it2exp.compose import compose  # noqa: E402
from it2exp.experiment import batch_inputs, design  # noqa: E402

BASELINE = hasattr(compiled, "simulate_compiled")  # the hand-kept kernels of before
simulate = compiled.simulate_compiled if BASELINE else compiled.simulate
CASE3 = ["experiment=case3"] + (["sim.engine=numba"] if BASELINE else [])
N_RUNS, WORKERS = 1000, 2


def inputs(seeds):
    cfg = compose(CASE3)
    return batch_inputs(cfg, design(cfg), list(seeds))


def peak_gib() -> float:
    with open("/proc/self/status") as status:
        return next(int(line.split()[1]) for line in status if line.startswith("VmHWM:")) / 2**20


def measure(what: str) -> dict:
    if what == "compile":
        simulate(*inputs([0]))
        return {"seconds": time.perf_counter() - START}
    if what == "single":
        one, block = inputs([0]), inputs(range(64))
        simulate(*one), simulate(*block)  # warm
        times = []
        for _ in range(5):
            started = time.perf_counter()
            simulate(*one)
            times.append(time.perf_counter() - started)
        started = time.perf_counter()
        simulate(*block)
        return {"single_ms": 1e3 * statistics.median(times), "block_ms_per_run": 1e3 * (time.perf_counter() - started) / 64}
    from it2exp.runner import batches, simulate_batches

    cfg = compose(CASE3)
    work = batches(list(range(N_RUNS)), int(cfg.batch_size))
    started = time.perf_counter()
    results = [r for _, batch in simulate_batches(cfg, work, WORKERS) for r in batch]
    seconds = time.perf_counter() - started
    assert sorted(r["seed"] for r in results) == list(range(N_RUNS)), "the job lost or duplicated runs"
    return {"seconds": seconds, "runs_per_s": N_RUNS / seconds, "peak_gib": peak_gib(),
            "diverged": sum(r["status"] != "ok" for r in results)}


if __name__ == "__main__":
    print(json.dumps(measure(sys.argv[1])), flush=True)
