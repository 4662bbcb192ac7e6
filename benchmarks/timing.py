"""What every benchmark shares: the median wall time of repeated calls and the load line
(the machine is shared, so every figure is a median and is printed with the load)."""
from __future__ import annotations

import os
import statistics
import time


def median_seconds(call, repeats):
    """Median wall time of `repeats` calls of call()."""
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        call()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def load_line() -> str:
    return "load average (1, 5, 15 min): %.2f %.2f %.2f on %d CPUs" % (*os.getloadavg(), os.cpu_count())
