"""`it2exp-report [RUN_OR_SWEEP_DIR ...] [--out reports/]`: figures, tables, claims, REPRODUCTION.md.

Collects every `traces.h5` below the given paths, identifies each file's cell from the
config stored in it, and writes into the output directory:
  fig01_hysteresis.{png,pdf}, fig06..fig14_<case>_{outputs,errors,control}.{png,pdf},
  table1.{md,csv,tex}, table_2x2.{md,csv}, replicas.csv, claims.{md,json}, REPRODUCTION.md.
It never simulates. Errors in the inputs give one line on stderr and exit status 2.
The output directory must be new, empty, or one the report wrote before (it lists what
it wrote in `.it2exp-report`), so a directory of other files is never overwritten.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import List, Optional

import numpy as np

from . import APPROXIMATORS, CONTROLLERS, Collection, ReportError, atomic_write_text, collect, cfg_get
from .replicas import STABLE_THRESHOLD, check_threshold

DEFAULT_INPUT = "experiments/reproduce"
PROG = "it2exp-report"
MANIFEST = ".it2exp-report"  # in the output directory: the files the report wrote, one a line


def _written(out: Path) -> set:
    try:
        return set((out / MANIFEST).read_text(encoding="utf-8").split("\n")) - {""}
    except FileNotFoundError:
        return set()


def check_out_dir(out: Path) -> None:
    """Refuse an output directory that cannot be made, or that holds files and was not
    written by the report (no manifest): the report would overwrite them unasked."""
    if out.exists() and not out.is_dir():
        raise ReportError(f"--out {out}: exists and is not a directory")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ReportError(f"--out {out}: cannot create the directory ({exc.strerror or exc})") from None
    if not (out / MANIFEST).exists():
        others = sorted(p.name for p in out.iterdir())
        if others:
            shown = ", ".join(others[:3]) + (f", ... ({len(others)} entries)" if len(others) > 3 else "")
            raise ReportError(f"--out {out}: holds files the report did not write ({shown}); "
                              "choose a new or empty directory")


def _record_written(out: Path, before: dict) -> None:
    """Add to the manifest every file of `out` that the report created or replaced."""
    now = {p.name: p.stat().st_mtime_ns for p in out.iterdir() if p.is_file() and p.name != MANIFEST}
    names = _written(out) | {name for name, mtime in now.items() if before.get(name) != mtime}
    atomic_write_text(out / MANIFEST, "".join(f"{name}\n" for name in sorted(names)))


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0])
    p.add_argument("paths", nargs="*", metavar="RUN_OR_SWEEP_DIR",
                   help=f"run or sweep directories (or traces.h5 files); default {DEFAULT_INPUT}")
    p.add_argument("--out", default="reports", help="output directory (default: reports/)")
    p.add_argument("--errata", default="reports/ERRATA.md",
                   help="the errata register REPRODUCTION.md links to (default: reports/ERRATA.md)")
    p.add_argument("--no-figures", action="store_true", help="write tables and claims only")
    p.add_argument("--stable-threshold", default=str(STABLE_THRESHOLD), metavar="SPREAD",
                   help="a cell is stable when no replica diverged and every IAE/IAU relative spread "
                        f"(max - min)/|median| over its replicas is below this (> 0; default {STABLE_THRESHOLD:g})")
    return p


def consistency_notes(coll: Collection) -> List[str]:
    """Cross-check stored IAE against the trace: which reading (integral or mean) it matches."""
    notes = []
    for cell in sorted(coll.cells.values(), key=lambda c: (c.case_name, c.approximator, c.controller)):
        rep = next(iter(cell.ok_runs), None)
        if rep is None or len(rep.t) < 2:
            continue
        stored = rep.vector_attr("IAE", cell.m)
        if not np.isfinite(stored).all():
            notes.append(f"{'/'.join(cell.key)}: run {rep.run_id} has no finite stored IAE")
            continue
        e = np.abs(rep.e)
        integral = np.sum(0.5 * (e[1:] + e[:-1]) * np.diff(rep.t)[:, None], axis=0)
        span = rep.t[-1] - rep.t[0]
        readings = {"integral": integral, "mean": integral / span if span > 0 else integral}
        tol = lambda a, b: np.allclose(a, b, rtol=0.02, atol=1e-9)  # noqa: E731
        match = [k for k, v in readings.items() if tol(stored, v)]
        declared = cfg_get(cell.config, "errata.metric")
        if not match:
            notes.append(f"{'/'.join(cell.key)}: stored IAE {np.round(stored, 4).tolist()} matches neither "
                         f"the trapezoid integral of |e| {np.round(integral, 4).tolist()} nor its time mean")
        elif declared is not None and declared not in match:
            notes.append(f"{'/'.join(cell.key)}: config says errata.metric={declared} but the stored IAE "
                         f"matches the {match[0]} reading of the trace")
    return notes


def _grid_notes(coll: Collection) -> List[str]:
    notes = []
    metrics = sorted({str(cfg_get(c.config, "errata.metric", "unstated")) for c in coll.cells.values()})
    notes.append("IAE/IAU reading in the configs (errata item 8, `errata.metric`): " + ", ".join(metrics))
    for case_name in coll.case_names():
        missing = [f"{a}+{c}" for a in APPROXIMATORS for c in CONTROLLERS if coll.get(case_name, a, c) is None]
        if missing:
            notes.append(f"{case_name}: no traces for " + ", ".join(missing))
    for cell in sorted(coll.cells.values(), key=lambda c: c.key):
        if cell.n_diverged:
            notes.append(f"{'/'.join(cell.key)}: {cell.n_diverged}/{len(cell.runs)} runs diverged")
    return notes


def _sources(coll: Collection) -> List[str]:
    """One line per cell: the cell, its trace file (relative to the working directory when below it), runs."""
    lines = []
    for cell in sorted(coll.cells.values(), key=lambda c: (c.case is None, c.case or 0, c.case_name,
                                                           c.approximator, c.controller)):
        try:
            shown = cell.path.resolve().relative_to(Path.cwd().resolve()).as_posix()
        except ValueError:
            shown = cell.path.as_posix()
        lines.append(f"{cell.case_name} {cell.approximator}+{cell.controller}: `{shown}` "
                     f"({len(cell.ok_runs)}/{len(cell.runs)} runs ok)")
    return lines


def run(paths, out_dir, errata_path, figures: bool = True, backlash_fn=None,
        stable_threshold: float = STABLE_THRESHOLD) -> dict:
    """Build the whole report; returns what was written. Raises ReportError on bad inputs."""
    from . import claims as claims_mod
    from . import markdown, replicas, table1

    threshold = check_threshold(stable_threshold)
    coll = collect(paths)
    out = Path(out_dir)
    check_out_dir(out)
    before = {p.name: p.stat().st_mtime_ns for p in out.iterdir() if p.is_file()}
    notes = _grid_notes(coll)
    reps = replicas.write_replicas(coll, out, threshold, table1.VALUE_DECIMALS)
    figs = []
    if figures:
        from . import figures as figures_mod
        figs = figures_mod.write_figures(coll, out, backlash_fn=backlash_fn, reps=reps["replicas"])
        if not any(f["number"] == 1 for f in figs):
            notes.append("Fig. 1 not drawn: it2exp.hysteresis.backlash is not available")
    tables = table1.write_tables(coll, out, reps["replicas"])
    cl = claims_mod.write_claims(coll, out)
    notes += consistency_notes(coll)
    text = markdown.reproduction_markdown(
        out_dir=out,
        table1_md=(out / "table1.md").read_text(encoding="utf-8"),
        table_2x2_md=(out / "table_2x2.md").read_text(encoding="utf-8"),
        claims_md=(out / "claims.md").read_text(encoding="utf-8"),
        replicas_md=reps["markdown"], replicas=list(reps["replicas"].values()),
        figures=figs, sources=_sources(coll),
        errata_path=errata_path, notes=notes)
    atomic_write_text(out / "REPRODUCTION.md", text)
    _record_written(out, before)
    return {"collection": coll, "figures": figs, "tables": tables, "claims": cl, "replicas": reps["replicas"],
            "reproduction": out / "REPRODUCTION.md", "notes": notes}


# `it2exp-report <page> ...`: the pages of the studies beyond the paper (their own options).
PAGES = {"montecarlo": "montecarlo", "ablation": "ablation", "calibration": "calibration", "guard": "guard",
         "comparators": "comparators"}


def main(argv: Optional[List[str]] = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv and argv[0] in PAGES:
        import importlib
        return importlib.import_module(f"{__package__}.{PAGES[argv[0]]}").main(argv[1:])
    args = _parser().parse_args(argv)
    paths = args.paths or [DEFAULT_INPUT]
    try:
        result = run(paths, args.out, args.errata, figures=not args.no_figures,
                     stable_threshold=args.stable_threshold)
    except ReportError as exc:
        print(f"{PROG}: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    except OSError as exc:  # writing the outputs (a full disk, a directory made read-only meanwhile)
        print(f"{PROG}: error: --out {args.out}: {exc.strerror or exc}"
              f"{f' ({exc.filename})' if exc.filename else ''}", file=sys.stderr)
        return 2
    coll = result["collection"]
    verdicts = [r["verdict"] for r in result["claims"]["results"]]
    print(f"{PROG}: {len(coll.cells)} cells, {len(result['figures'])} figures, "
          f"{len(verdicts)} claims ({sum(v == 'reproduced' for v in verdicts)} reproduced) -> {args.out}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
