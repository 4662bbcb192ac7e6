"""The runner's test hook (it2exp.runner.FLUSH_HOOK): hold a job right after its k-th
flushed batch, whatever the machine's load, for a kill or a signal to land mid-run."""
from __future__ import annotations

import os
import queue
import threading
from pathlib import Path

from it2exp.runner import FLUSH_HOOK


class FlushHook:
    """A FIFO the job writes "<written> <total>" into after each flushed batch. `env` runs
    a job with it; `wait(k)` returns once the job has flushed its k-th batch and leaves it
    blocked before it writes any more (the job opens the FIFO again, and no one reads)."""

    def __init__(self, directory: Path, env: dict):
        self.path = Path(directory) / "flushed.fifo"
        os.mkfifo(self.path)
        self.env = {**env, FLUSH_HOOK: str(self.path)}
        self._lines: queue.Queue = queue.Queue()
        self._read = 0

    def _reader(self, count: int) -> None:
        for _ in range(count):
            with open(self.path) as fifo:  # blocks until the job opens it after a flush
                self._lines.put(fifo.read().split())

    def wait(self, k: int, proc, bound: float = 600.0) -> tuple[int, int]:
        """(runs written, runs to do) at the job's k-th flush; fails if the job ends first.
        `bound` only ends a test whose job never gets there; it is not an expected duration."""
        threading.Thread(target=self._reader, args=(k - self._read,), daemon=True).start()
        line = None
        for _ in range(k - self._read):
            while True:
                try:
                    line = self._lines.get(timeout=1.0)
                    break
                except queue.Empty:
                    assert proc.poll() is None, f"the job ended (exit {proc.returncode}) before flush {k}"
                    bound -= 1.0
                    assert bound > 0, f"no flush {k}"
        self._read = k
        return int(line[0]), int(line[1])
