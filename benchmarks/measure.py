"""Run a command (a sweep) and append its wall time and peak memory to a JSON log.

    python benchmarks/measure.py --log DIR/resources.json --count DIR -- CMD ...

`make montecarlo` wraps its sweep in this; the Monte Carlo page (it2exp/report/montecarlo.py)
shows the last record of DIR/resources.json. The peak memory is the sum of the RSS of the
command's process tree, sampled with psutil every `--interval` s (the getrusage maximum of
the largest single child when psutil is missing); `--count DIR` counts the complete runs
below DIR before and after, so a resumed sweep says how many runs it simulated.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from datetime import datetime, timezone
from pathlib import Path
from typing import List, Optional, Sequence

from it2exp import traces
from it2exp.report import atomic_write_text
from it2exp.report.frame import find_traces


def _count_runs(root: Optional[str]) -> int:
    if not root or not Path(root).exists():
        return 0
    return sum(len(traces.completed_seeds(p)) for p in find_traces([root]))


def _tree_rss(proc) -> int:
    import psutil

    total = 0
    try:
        members = [proc] + proc.children(recursive=True)
    except psutil.Error:
        return 0
    for p in members:
        try:
            total += p.memory_info().rss
        except psutil.Error:
            pass
    return total


def measure(command: Sequence[str], log_path, count: Optional[str] = None, interval: float = 0.25) -> int:
    """Run `command`; append {wall_s, peak_rss_tree_mib, max_rss_single_mib, ...} to the JSON list at `log_path`."""
    import resource

    before = _count_runs(count)
    started = datetime.now(timezone.utc).isoformat(timespec="seconds")
    t0 = time.perf_counter()
    child = subprocess.Popen(list(command))
    peak = 0
    try:
        import psutil

        watched = psutil.Process(child.pid)
    except Exception:  # psutil missing: only the rusage maximum is available
        watched = None
    while child.poll() is None:
        if watched is not None:
            peak = max(peak, _tree_rss(watched))
        time.sleep(interval)
    wall = time.perf_counter() - t0
    single = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024.0  # KiB -> MiB (Linux)
    record = {"started": started, "command": " ".join(command), "returncode": child.returncode,
              "wall_s": round(wall, 2), "peak_rss_tree_mib": round(max(peak / 2**20, single), 1),
              "max_rss_single_mib": round(single, 1), "interval_s": interval, "cpus": os.cpu_count(),
              "runs_before": before, "runs_after": _count_runs(count)}
    log_path = Path(log_path)
    try:
        records = json.loads(log_path.read_text()) if log_path.is_file() else []
    except ValueError:
        records = []
    records.append(record)
    atomic_write_text(log_path, json.dumps(records, indent=1) + "\n")
    print(f"measure: {wall:.1f} s wall, peak {record['peak_rss_tree_mib']:.0f} MiB (tree), "
          f"{record['runs_after'] - before} runs simulated -> {log_path}", file=sys.stderr)
    return child.returncode


def main(argv: Optional[List[str]] = None) -> int:
    p = argparse.ArgumentParser(prog="benchmarks/measure.py", description=measure.__doc__)
    p.add_argument("--log", required=True, help="JSON log to append to")
    p.add_argument("--count", help="directory whose complete runs are counted before and after")
    p.add_argument("--interval", type=float, default=0.25)
    p.add_argument("command", nargs=argparse.REMAINDER)
    args = p.parse_args(argv)
    cmd = args.command[1:] if args.command[:1] == ["--"] else args.command
    if not cmd:
        p.error("no command given (put it after --)")
    Path(args.log).parent.mkdir(parents=True, exist_ok=True)
    return measure(cmd, args.log, args.count, args.interval)


if __name__ == "__main__":
    sys.exit(main())
