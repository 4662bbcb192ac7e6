"""The runner's test hook (it2exp.runner.FLUSH_HOOK): hold a job right after its k-th
flushed batch, whatever the machine's load, for a kill, a signal or a second job to land
mid-run, then let it go on."""
from __future__ import annotations

import errno
import os
import time
from pathlib import Path

from it2exp.runner import FLUSH_HOOK


class FlushHook:
    """Two FIFOs: the job writes "<written> <total>" into the first after each flushed
    batch, then waits until the second (`.ack`) is opened and closed. `env` runs a job with
    the hook; `wait(k, proc)` returns once the job has flushed its k-th batch and leaves it
    held there; `release(proc)` lets it go on (to be held at its next flush)."""

    def __init__(self, directory: Path, env: dict, bound: float = 600.0):
        self.path = Path(directory) / "flushed.fifo"
        os.mkfifo(self.path)
        os.mkfifo(f"{self.path}.ack")
        self.env = {**env, FLUSH_HOOK: str(self.path)}
        self.flushes = 0  # read so far
        self.held = False
        self.bound = bound  # only ends a test whose job never gets there; not an expected duration

    def _open(self, path: str, flags: int, proc) -> int:
        """Open a FIFO end without blocking on a job that has ended."""
        deadline = time.monotonic() + self.bound
        while True:
            try:
                return os.open(path, flags | os.O_NONBLOCK)
            except OSError as exc:
                if exc.errno != errno.ENXIO:  # ENXIO: no reader at the other end yet
                    raise
            assert proc.poll() is None, f"the job ended (exit {proc.returncode}) before its flush {self.flushes + 1}"
            assert time.monotonic() < deadline, f"no flush {self.flushes + 1}"
            time.sleep(0.01)

    def _read_line(self, proc) -> list[str]:
        fd = self._open(str(self.path), os.O_RDONLY, proc)
        data, deadline = b"", time.monotonic() + self.bound
        try:
            while not data.endswith(b"\n"):
                try:
                    chunk = os.read(fd, 64)
                except BlockingIOError:
                    chunk = None
                if chunk is None or chunk == b"":
                    assert proc.poll() is None, f"the job ended (exit {proc.returncode}) before its flush"
                    assert time.monotonic() < deadline, "no flush line"
                    time.sleep(0.01)
                    continue
                data += chunk
        finally:
            os.close(fd)
        return data.split()

    def release(self, proc) -> None:
        if self.held:
            os.close(self._open(f"{self.path}.ack", os.O_WRONLY, proc))
            self.held = False

    def wait(self, k: int, proc) -> tuple[int, int]:
        """(runs written, runs to do) at the job's k-th flush (counted over the hook's life)."""
        line = None
        while self.flushes < k:
            self.release(proc)
            line = self._read_line(proc)
            self.flushes += 1
            self.held = True
        return int(line[0]), int(line[1])
