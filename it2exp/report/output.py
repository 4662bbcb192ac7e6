"""Where a report writes: guarded, locked and all or nothing.

A command declares its targets before any work: directories it fills (`--out DIR`) and
single files (`--out FILE`). `Output` then, for each directory concerned,

1. takes its lock: an flock on the directory itself, released by the kernel however the
   process ends; a second report into the same directory is refused, not interleaved;
2. finishes or drops what a killed report left (`recover`);
3. refuses what the report did not write: a directory target that holds files but no
   manifest, a file target that exists and is not in its directory's manifest.

`publish(files)` writes every file into a staging directory inside the target directory,
marks the set complete (the commit point), then renames each file into place and adds
its name to the manifest. A report killed before the commit point leaves the old files
(its staging is dropped by the next report); one killed after it leaves the new files
once the next report into the directory, or `recover`, has moved the rest. A full disk
fails before the commit point. Files are created with the user's umask (0644 under 022).
"""
from __future__ import annotations

import fcntl
import os
import shutil
from pathlib import Path
from typing import Dict, Iterable, List, Tuple, Union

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
        self.dirs = [Path(d) for d in dirs]
        self.files = [Path(f) for f in files]
        self._fds: List[int] = []
        self._made: List[Path] = []

    # ------------------------------------------------------------------ opening
    def _check_shapes(self) -> None:
        for d in self.dirs:
            if d.exists() and not d.is_dir():
                raise ReportError(f"--out {d}: exists and is not a directory")
        for f in self.files:
            if f.is_dir():
                raise ReportError(f"--out {f}: is a directory; name the file to write")

    def _make(self, directory: Path) -> None:
        missing = [p for p in [directory, *directory.parents] if not p.exists()]
        try:
            directory.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise ReportError(f"--out {directory}: cannot create the directory ({exc.strerror or exc})") from None
        self._made += missing

    def _lock(self, directory: Path) -> None:
        fd = os.open(directory, os.O_RDONLY | os.O_DIRECTORY)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise ReportError(f"--out {directory}: another it2exp-report is writing into it; "
                              "wait for it to end or choose another --out") from None
        self._fds.append(fd)

    def _check_foreign(self) -> None:
        for d in self.dirs:
            others = [p.name for p in d.iterdir() if p.name not in OURS]
            if others and not (d / MANIFEST).is_file():
                raise ReportError(f"--out {d}: holds files the report did not write ({_shown(others)}); "
                                  "choose a new or empty directory")
        for f in self.files:
            if f.exists() and f.name not in written(f.parent):
                raise ReportError(f"--out {f}: a file the report did not write; choose another name")

    def __enter__(self) -> "Output":
        self._check_shapes()
        try:
            for d in dict.fromkeys(p.resolve() for p in self.dirs + [f.parent for f in self.files]):
                self._make(d)
                self._lock(d)
                recover(d)
            self._check_foreign()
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

    # ------------------------------------------------------------------ writing
    def _place(self, path: Path) -> Tuple[Path, str]:
        """(directory, name) of an output file, refused when it is outside the targets."""
        path = Path(path)
        if path in self.files or any(path.parent == d for d in self.dirs):
            return path.parent.resolve(), path.name
        raise ReportError(f"{path}: not below the outputs this command declared")

    def publish(self, files: Dict[Path, Content]) -> None:
        """Write `files` ({path: text or bytes}) all or nothing (see the module docstring)."""
        by_dir: Dict[Path, Dict[str, Content]] = {}
        for path, content in files.items():
            d, name = self._place(path)
            by_dir.setdefault(d, {})[name] = content
        for d, named in by_dir.items():
            ours = written(d)
            clash = [n for n in named if (d / n).exists() and n not in ours]
            if clash:
                raise ReportError(f"--out {d}: holds {_shown(clash)}, which the report did not write; "
                                  "choose another --out")
        for d, named in by_dir.items():
            stage = d / STAGE
            try:
                stage.mkdir()
                for name, content in named.items():
                    (stage / name).write_bytes(content.encode("utf-8") if isinstance(content, str) else content)
                atomic_write_text(stage / COMMITTED, "".join(f"{n}\n" for n in sorted(named)))
            except BaseException:
                shutil.rmtree(stage, ignore_errors=True)
                raise
            recover(d)
