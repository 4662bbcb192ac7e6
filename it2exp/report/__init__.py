"""Report stage: read `traces.h5` files into one frame of runs, write figures, tables and pages.

The report never simulates. It reads what the runner wrote (the `traces.h5` contract in
docs/design.md) into one pandas DataFrame, one row per run (`frame.runs`), and identifies each
file's cell -- (case, approximator, controller) -- from the resolved config stored in the file's
root attribute `config`, not from its path. Every page is a groupby or pivot over that frame.

Modules: `frame` (the loader), `cells` (the cell, pair and metric names), `render` (number
formats, the missing mark, tables by pandas, the Jinja2 templates of templates/), `output`
(where a page writes), `replicas`, `table1`, `claims`, `figures`, and one module per page
that names a `COMMAND` (`reproduce`, `montecarlo`, `ablation`, `sweep`, `guard`,
`comparators`, `calibration`, `theory`, `plot`), the registry `cli` iterates.
"""
from __future__ import annotations

import os
import secrets
from pathlib import Path


class ReportError(RuntimeError):
    """A problem with the report's inputs; the CLI prints it as one line and exits non-zero."""


def cfg_get(cfg: dict, dotted: str, default=None):
    """cfg['a']['b'] for dotted = 'a.b' on a plain config dict, `default` where a key is missing."""
    node = cfg
    for part in dotted.split("."):
        if not isinstance(node, dict) or part not in node:
            return default
        node = node[part]
    return node


# --------------------------------------------------------------------------- writing
def atomic_write_bytes(path, data: bytes) -> None:
    """Write `data` to `path` via a temporary file in the same directory and a rename; the
    file gets the user's umask (os.open's 0o666, not mkstemp's 0o600)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def atomic_write_text(path, text: str) -> None:
    atomic_write_bytes(path, text.encode("utf-8"))
