"""Report stage: `traces.h5` files read into one frame of runs (`frame`), pages written from it.

The report never simulates; a file's cell (case, approximator, controller) comes from the config
stored in the file, not from its path. The modules and the page registry: docs/report.md.
"""
from __future__ import annotations

import os
import secrets
from dataclasses import dataclass
from pathlib import Path


class ReportError(RuntimeError):
    """A problem with the report's inputs; the CLI prints it as one line and exits non-zero."""


@dataclass(frozen=True)
class Page:
    """A page module's subcommand (its `PAGE`): name, place in the help, one-line help, and its
    arguments, each `arg(...)` as argparse's add_argument takes them; the module's `main(args)` runs it."""
    command: str
    order: int
    help: str
    arguments: tuple = ()


def arg(*names, **options) -> tuple:
    return names, options


NO_FIGURES = arg("--no-figures", action="store_true", help="write the tables and text only")


def cfg_get(cfg: dict, dotted: str, default=None):
    """cfg['a']['b'] for dotted = 'a.b' on a plain config dict, `default` where a key is missing."""
    node = cfg
    for part in dotted.split("."):
        if not isinstance(node, dict) or part not in node:
            return default
        node = node[part]
    return node


def atomic_write_text(path, text: str) -> None:
    """Write `text` to `path` via a temporary file in the same directory and a rename; the file
    gets the user's umask (os.open's 0o666, not mkstemp's 0o600)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(text.encode("utf-8"))
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
