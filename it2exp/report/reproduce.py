"""`it2exp-report [reproduce] [RUN_OR_SWEEP_DIR ...] [--out reports/]`: the paper's Section 5.

fig01_hysteresis.{png,pdf}, fig06..fig14_<case>_{outputs,errors,control}.{png,pdf},
table1.{md,csv,tex}, table_2x2.{md,csv}, replicas.csv, claims.{md,json} and REPRODUCTION.md,
from the runs below the inputs (default experiments/reproduce), written together
(`output.Output`): into a directory that is new, empty, or one the report wrote before.
"""
from __future__ import annotations

import os
from pathlib import Path
from typing import List

import pandas as pd

from . import NO_FIGURES, Page, arg, claims as claims_mod, figures as figures_mod, table1
from .cells import APPROXIMATORS, CONTROLLERS, cell_name
from .frame import case_names, cells, config_value, load
from .output import Output
from .render import render, shown
from .replicas import STABLE_THRESHOLD, check_threshold, write_replicas

DEFAULT_INPUT = "experiments/reproduce"


PAGE = Page("reproduce", 0, "the paper's Section 5 (the default)", (
    arg("paths", nargs="*", metavar="RUN_OR_SWEEP_DIR",
        help=f"run or sweep directories (or traces.h5 files); default {DEFAULT_INPUT}"),
    arg("--out", default="reports", help="output directory (default: reports/)"),
    arg("--errata", default="reports/ERRATA.md",
        help="the errata register REPRODUCTION.md links to (default: reports/ERRATA.md)"),
    arg("--stable-threshold", default=str(STABLE_THRESHOLD), metavar="SPREAD",
        help="a cell is stable when no replica diverged and every IAE/IAU relative spread "
             f"(max - min)/|median| over its replicas is below this (> 0; default {STABLE_THRESHOLD:g})"),
    NO_FIGURES))


def _grid_notes(frame: pd.DataFrame) -> List[str]:
    table = cells(frame)
    metrics = sorted({str(m) for m in config_value(frame, "errata.metric", "unstated")})
    notes = ["IAE/IAU reading in the configs (errata item 8, `errata.metric`): " + ", ".join(metrics)]
    for case_name in case_names(frame):
        missing = [cell_name(a, c) for a in APPROXIMATORS for c in CONTROLLERS if (case_name, a, c) not in table.index]
        if missing:
            notes.append(f"{case_name}: no traces for " + ", ".join(missing))
    for key, cell in table.sort_index().iterrows():
        if cell["diverged"]:
            notes.append(f"{'/'.join(key)}: {cell['diverged']}/{cell['runs']} runs diverged")
    return notes


def _rel(target, start) -> str:
    return Path(os.path.relpath(Path(target).resolve(), Path(start).resolve())).as_posix()


def run(paths, out_dir, errata_path, figures: bool = True, backlash_fn=None,
        stable_threshold: float = STABLE_THRESHOLD) -> dict:
    """Build the whole report; returns what was written. Raises ReportError on bad inputs."""
    threshold = check_threshold(stable_threshold)
    out = Path(out_dir)
    with Output(dirs=[out]) as output:
        frame, files = load(paths), {}
        notes = _grid_notes(frame)
        reps = write_replicas(frame, out, files, threshold, table1.VALUE_DECIMALS)
        figs = figures_mod.write_figures(frame, out, files, backlash_fn, reps["replicas"]) if figures else []
        if figures and not any(f["number"] == 1 for f in figs):
            notes.append("Fig. 1 not drawn: it2exp.hysteresis.backlash is not available")
        tables = table1.write_tables(frame, out, files, reps["replicas"])
        cl = claims_mod.write_claims(frame, out, files)
        classified = list(reps["replicas"].values())
        counts = sorted({r.runs for r in classified})
        moves = sorted({r.x0_move for r in classified if r.runs > 1})
        count = {k: sum(r.klass == k for r in classified) for k in ("stable", "erratic", "single")}
        files[out / "REPRODUCTION.md"] = render(
            "reproduction.md.j2", errata=_rel(errata_path, out), notes=notes, replicas=bool(classified),
            findings=_rel(Path(errata_path).with_name("FINDINGS.md"), out), threshold=threshold,
            runs=(f"{counts[0]}" if len(counts) == 1 else f"{counts[0]}-{counts[-1]}") if counts else "",
            moves=", ".join(f"{m:g}" for m in moves), n_stable=count["stable"], n_erratic=count["erratic"],
            n_single=count["single"], unmoved=0.0 in moves, replicas_table=reps["table"],
            table1_md=tables["table1.md"], table_2x2_md=tables["table_2x2.md"], claims_md=files[out / "claims.md"],
            figures=[{"title": f["title"], "png": _rel(f["png"], out), "pdf": _rel(f["pdf"], out)} for f in figs],
            # one line per cell: its trace file (relative to the working directory when below it), its runs
            sources=[f"{case} {cell_name(a, c)}: `{shown(cell['path'])}` ({cell['ok']}/{cell['runs']} runs ok)"
                     for (case, a, c), cell in cells(frame).iterrows()])
        output.publish(files)
    return {"frame": frame, "figures": figs, "tables": tables, "claims": cl, "replicas": reps["replicas"],
            "reproduction": out / "REPRODUCTION.md", "notes": notes}


def main(args) -> str:
    result = run(args.paths or [DEFAULT_INPUT], args.out, args.errata, figures=not args.no_figures,
                 stable_threshold=args.stable_threshold)
    verdicts = [r["verdict"] for r in result["claims"]]
    return (f"{len(cells(result['frame']))} cells, {len(result['figures'])} figures, "
            f"{len(verdicts)} claims ({sum(v == 'reproduced' for v in verdicts)} reproduced) -> {args.out}")
