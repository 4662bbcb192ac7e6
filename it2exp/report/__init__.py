"""Report stage: read `traces.h5` files, group them into cells, write figures and tables.

The report never simulates. It reads what the runner wrote (the `traces.h5` contract in
docs/design.md) and identifies each file's cell -- (case, approximator, controller) -- from the
resolved config stored in the file's root attribute `config`, not from its path.

The "paper comparison" pair (reports/ERRATA.md, item 9):
  type-1 = approximator `type1` + controller `baseline`  (our reading of [24])
  type-2 = approximator `it2`   + controller `iait2f`    (the paper's IAIT2F)

Modules: `figures` (Figs. 1, 6-14), `table1` (Table 1 and the 2x2 tables), `claims`
(Sections 5.1-5.4 as data with verdicts), `markdown` (REPRODUCTION.md), `cli`.
"""
from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Dict, Iterable, List, Optional, Tuple

import numpy as np


class ReportError(RuntimeError):
    """A problem with the report's inputs; the CLI prints it as one line and exits non-zero."""


from .cells import APPROXIMATORS, CONTROLLERS, PAIR, SIDES, case_number, side_of  # noqa: E402,F401



# --------------------------------------------------------------------------- reading
_DATASETS = ("t", "y", "y_ref", "u", "u_applied")
_META_LISTS = ("output_names", "output_units", "input_names", "input_units", "state_names", "state_units")


def _attr_list(value) -> List[str]:
    if value is None:
        return []
    if isinstance(value, (str, bytes)):
        return [str(value)]
    return [str(v) for v in np.asarray(value).ravel().tolist()]


def read_traces(path) -> Tuple[dict, Dict[str, dict]]:
    """One trace file in the shape `Cell` holds: `it2exp.traces.read_traces` (complete runs only)."""
    import yaml
    from it2exp import traces

    raw_meta, raw_runs = traces.read_traces(path, datasets=list(_DATASETS))
    if "config" not in raw_meta:
        raise ReportError(f"{path}: no root attribute 'config'")
    meta = {"config": yaml.safe_load(str(raw_meta["config"])) or {}}
    for key in _META_LISTS:
        meta[key] = _attr_list(raw_meta.get(key))
    runs = {}
    for run_id, raw in raw_runs.items():
        run = {name: np.asarray(v, dtype=float) for name, v in raw["datasets"].items()}
        run["attrs"] = {"seed": raw["seed"], "status": raw["status"],
                        "diverged_time": raw.get("diverged_time"), **raw.get("metrics", {})}
        runs[str(run_id)] = run
    return meta, runs


# --------------------------------------------------------------------------- model
@dataclass
class Run:
    run_id: str
    seed: int
    status: str
    t: np.ndarray
    y: np.ndarray
    y_ref: np.ndarray
    u: np.ndarray
    u_applied: Optional[np.ndarray]
    attrs: dict

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    @property
    def e(self) -> np.ndarray:
        """Tracking error y - y_ref, (T, m)."""
        return self.y - self.y_ref

    def vector_attr(self, name: str, m: int) -> np.ndarray:
        """A per-output attribute as an (m,) float array; NaN where absent or mis-shaped."""
        v = self.attrs.get(name)
        try:
            arr = np.asarray(v, dtype=float).ravel()
        except (TypeError, ValueError):
            arr = np.empty(0)
        if arr.size == m:
            return arr.copy()
        return np.full(m, np.nan)

    def scalar_attr(self, name: str) -> float:
        v = self.attrs.get(name)
        if v is None:
            return float("nan")
        try:
            return float(np.asarray(v, dtype=float).ravel()[0])
        except (TypeError, ValueError, IndexError):
            return float("nan")


def cfg_get(cfg: dict, dotted: str, default=None):
    """cfg['a']['b'] for dotted = 'a.b' on a plain config dict, `default` where a key is missing."""
    node = cfg
    for part in dotted.split("."):
        if not isinstance(node, dict) or part not in node:
            return default
        node = node[part]
    return node


@dataclass
class Cell:
    """One trace file: one (case, approximator, controller) cell with its runs."""
    path: Path
    config: dict
    meta: dict
    runs: List[Run]

    @property
    def case_name(self) -> str:
        return str(cfg_get(self.config, "name", "default"))

    @property
    def case(self) -> Optional[int]:
        """The paper's case number when the config name says `case<N>`, else None."""
        return case_number(self.case_name)

    @property
    def approximator(self) -> str:
        return str(cfg_get(self.config, "approximator.kind", "?"))

    @property
    def controller(self) -> str:
        return str(cfg_get(self.config, "controller.kind", "?"))

    @property
    def key(self) -> Tuple[str, str, str]:
        return (self.case_name, self.approximator, self.controller)

    @property
    def side(self) -> Optional[str]:
        return side_of(self.approximator, self.controller)

    @property
    def horizon(self) -> float:
        h = cfg_get(self.config, "sim.horizon")
        if h is not None:
            return float(h)
        return max(float(r.t[-1]) for r in self.runs) if self.runs else 0.0

    @property
    def m(self) -> int:
        for r in self.runs:
            return int(r.y.shape[1])
        return len(self.meta.get("output_names") or [])

    @property
    def ok_runs(self) -> List[Run]:
        return [r for r in self.runs if r.ok]

    @property
    def n_diverged(self) -> int:
        return sum(1 for r in self.runs if not r.ok)

    def representative(self) -> Optional[Run]:
        """The run drawn in the figures: the lowest seed among ok runs (else among all)."""
        pool = self.ok_runs or self.runs
        return min(pool, key=lambda r: (r.seed, r.run_id)) if pool else None

    def names(self, kind: str) -> List[str]:
        """Output or input names (kind = 'output' | 'input'), padded to m."""
        names = list(self.meta.get(f"{kind}_names") or [])
        sym = "y" if kind == "output" else "u"
        return [names[i] if i < len(names) and names[i] else f"{sym}{i + 1}" for i in range(self.m)]

    def units(self, kind: str) -> List[str]:
        units = list(self.meta.get(f"{kind}_units") or [])
        return [units[i] if i < len(units) else "" for i in range(self.m)]

    def metric_runs(self, name: str) -> np.ndarray:
        """A per-output attribute (IAE, IAU, ...) of every ok run, (ok runs, m)."""
        return np.array([r.vector_attr(name, self.m) for r in self.ok_runs], dtype=float).reshape(-1, self.m)

    @property
    def metric_reading(self) -> str:
        """What Table 1's IAE/IAU are taken to be (config `errata.metric`, errata item 8)."""
        return str(cfg_get(self.config, "errata.metric", "integral"))

    def table_metric_runs(self, kind: str) -> np.ndarray:
        """IAE or IAU of every ok run, (ok runs, m), in the config's reading: the integral, or its
        time mean (`<kind>_mean`, else the integral over the run's span)."""
        if self.metric_reading != "mean":
            return self.metric_runs(kind)
        mean = self.metric_runs(f"{kind}_mean")
        if np.isnan(mean).all() and self.ok_runs:
            span = float(self.ok_runs[0].t[-1] - self.ok_runs[0].t[0]) or 1.0
            mean = self.metric_runs(kind) / span
        return mean

    def scalar_runs(self, name: str) -> np.ndarray:
        return np.array([r.scalar_attr(name) for r in self.ok_runs], dtype=float)


def _to_run(run_id: str, data: dict) -> Run:
    attrs = data.get("attrs", {})
    status = str(attrs.get("status", "ok")).strip().lower()
    try:
        seed = int(attrs.get("seed", 0))
    except (TypeError, ValueError):
        seed = 0
    t = np.asarray(data["t"], dtype=float).ravel()

    def _2d(a):  # (T,) or (T, m) -> (T, m)
        if a is None:
            return None
        return np.asarray(a, dtype=float).reshape(len(t), -1)

    return Run(run_id=run_id, seed=seed, status=status, t=t, y=_2d(data["y"]),
               y_ref=_2d(data["y_ref"]), u=_2d(data["u"]), u_applied=_2d(data.get("u_applied")),
               attrs=attrs)


def load_cell(path) -> Cell:
    meta, runs = read_traces(path)
    try:
        run_list = [_to_run(rid, data) for rid, data in runs.items()]
    except KeyError as exc:
        raise ReportError(f"{path}: a run lacks dataset {exc}") from None
    run_list.sort(key=lambda r: (r.seed, r.run_id))
    return Cell(path=Path(path), config=meta.get("config") or {}, meta=meta, runs=run_list)


@dataclass
class Collection:
    """All cells found, keyed by (case_name, approximator, controller)."""
    cells: Dict[Tuple[str, str, str], Cell] = field(default_factory=dict)

    def get(self, case, approximator: str, controller: str) -> Optional[Cell]:
        """Cell by case number (int) or case name (str)."""
        for cell in self.cells.values():
            if (cell.case == case if isinstance(case, int) else cell.case_name == case) and \
                    cell.approximator == approximator and cell.controller == controller:
                return cell
        return None

    def side(self, case, side: str) -> Optional[Cell]:
        return self.get(case, *PAIR[side])

    def case_names(self) -> List[str]:
        """Case names, paper cases first in numeric order, then the others alphabetically."""
        names = {c.case_name: c.case for c in self.cells.values()}
        return sorted(names, key=lambda n: (names[n] is None, names[n] or 0, n))

    def case_numbers(self) -> List[int]:
        return sorted({c.case for c in self.cells.values() if c.case is not None})

    def case_name_of(self, case: int) -> Optional[str]:
        for c in self.cells.values():
            if c.case == case:
                return c.case_name
        return None


def collect(paths: Iterable) -> Collection:
    """Load every `traces.h5` under `paths`; raise ReportError if none, or if two files are one cell."""
    from .frame import runs

    # the runs frame checks what every page needs (paths, readable files, intact datasets)
    files = [Path(p) for p in runs(paths, check_datasets=True)["path"].unique()]
    coll = Collection()
    for f in files:
        cell = load_cell(f)
        other = coll.cells.get(cell.key)
        if other is not None:
            raise ReportError(
                f"two trace files are the same cell {'/'.join(cell.key)}: {other.path} and {f}; "
                "pass a narrower directory")
        coll.cells[cell.key] = cell
    return coll


# --------------------------------------------------------------------------- writing
def atomic_write_bytes(path, data: bytes) -> None:
    """Write `data` to `path` via a temporary file in the same directory and a rename."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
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
