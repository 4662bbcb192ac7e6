"""Where a report writes: declared targets, locked, guarded against foreign files, all or nothing.
The protocol (lock, manifest, staging and its commit point, recovery): docs/report.md, "Output"."""
from __future__ import annotations

import fcntl
import os
import shutil
from pathlib import Path
from typing import Dict, Iterable, List, Union

from . import ReportError, atomic_write_text

MANIFEST = ".it2exp-report"  # the names the report wrote into the directory, one a line
STAGE = ".it2exp-report.stage"  # the next set of files
COMMITTED = ".complete"  # in STAGE once every file is there: the names to move, one a line
OURS = (MANIFEST, STAGE)

Content = Union[str, bytes]


def written(directory: Path) -> set:
    """The names the manifest of `directory` lists (none when it has no manifest)."""
    try:
        return set((directory / MANIFEST).read_text(encoding="utf-8").split("\n")) - {""}
    except FileNotFoundError:
        return set()


def recover(directory: Path) -> None:
    """Finish a committed staging (move its files into place), or drop an uncommitted one."""
    stage = directory / STAGE
    if not stage.is_dir():
        return
    if (stage / COMMITTED).is_file():
        names = set((stage / COMMITTED).read_text(encoding="utf-8").split("\n")) - {""}
        atomic_write_text(directory / MANIFEST, "".join(f"{n}\n" for n in sorted(written(directory) | names)))
        for name in sorted(names):
            if (stage / name).exists():
                os.replace(stage / name, directory / name)
    shutil.rmtree(stage)


def _shown(names: Iterable[str]) -> str:
    names = sorted(names)
    return ", ".join(names[:3]) + (f", ... ({len(names)} entries)" if len(names) > 3 else "")


class Output:
    """The targets of one command: `dirs` filled by it, `files` written by it (see the module)."""

    def __init__(self, dirs: Iterable = (), files: Iterable = ()):
        self.dirs, self.files = [Path(d) for d in dirs], [Path(f) for f in files]
        self._fds: List[int] = []
        self._made: List[Path] = []

    def __enter__(self) -> "Output":
        """Check the targets' shapes, then per directory make it, lock it and recover it; then
        refuse a directory of foreign files or a foreign file target."""
        for d in self.dirs:
            if d.exists() and not d.is_dir():
                raise ReportError(f"--out {d}: exists and is not a directory")
        for f in self.files:
            if f.is_dir():
                raise ReportError(f"--out {f}: is a directory; name the file to write")
        try:
            for d in dict.fromkeys(p.resolve() for p in self.dirs + [f.parent for f in self.files]):
                missing = [p for p in [d, *d.parents] if not p.exists()]
                try:
                    d.mkdir(parents=True, exist_ok=True)
                except OSError as exc:
                    raise ReportError(f"--out {d}: cannot create the directory ({exc.strerror or exc})") from None
                self._made += missing
                fd = os.open(d, os.O_RDONLY | os.O_DIRECTORY)
                try:
                    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)  # released by the kernel however we end
                except BlockingIOError:
                    os.close(fd)
                    raise ReportError(f"--out {d}: another it2exp-report is writing into it; "
                                      "wait for it to end or choose another --out") from None
                self._fds.append(fd)
                recover(d)
            for d in self.dirs:
                others = [p.name for p in d.iterdir() if p.name not in OURS]
                if others and not (d / MANIFEST).is_file():
                    raise ReportError(f"--out {d}: holds files the report did not write ({_shown(others)}); "
                                      "choose a new or empty directory")
            for f in self.files:
                if f.exists() and f.name not in written(f.parent):
                    raise ReportError(f"--out {f}: a file the report did not write; choose another name")
        except BaseException:
            self.__exit__(*([None] * 3))
            self._remove_made()
            raise
        return self

    def __exit__(self, kind, exc, tb) -> None:
        for fd in self._fds:
            os.close(fd)
        self._fds = []
        if isinstance(exc, ReportError):
            self._remove_made()  # bad input: leave nothing on disk

    def _remove_made(self) -> None:
        for p in self._made:  # deepest first; only those still empty
            try:
                p.rmdir()
            except OSError:
                break
        self._made = []

    def publish(self, files: Dict[Path, Content]) -> None:
        """Write `files` ({path: text or bytes}) all or nothing: staged, committed, then moved."""
        by_dir: Dict[Path, Dict[str, Content]] = {}
        for path, content in files.items():
            path = Path(path)
            if path not in self.files and not any(path.parent == d for d in self.dirs):
                raise ReportError(f"{path}: not below the outputs this command declared")
            by_dir.setdefault(path.parent.resolve(), {})[path.name] = content
        for d, named in by_dir.items():
            clash = [n for n in named if (d / n).exists() and n not in written(d)]
            if clash:
                raise ReportError(f"--out {d}: holds {_shown(clash)}, which the report did not write; "
                                  "choose another --out")
        for d, named in by_dir.items():
            stage = d / STAGE
            try:
                stage.mkdir()
                for name, content in named.items():
                    (stage / name).write_bytes(content.encode("utf-8") if isinstance(content, str) else content)
                atomic_write_text(stage / COMMITTED, "".join(f"{n}\n" for n in sorted(named)))  # the commit point
            except BaseException:
                shutil.rmtree(stage, ignore_errors=True)
                raise
            recover(d)
