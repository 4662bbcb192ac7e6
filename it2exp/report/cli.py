"""`it2exp-report [SUBCOMMAND] ...`: the report pages from trace files; it never simulates.

One parser, a subcommand per page; without one, `reproduce`:

  reproduce   [RUN_OR_SWEEP_DIR ...] [--out reports/]: the paper's Section 5, i.e.
              fig01_hysteresis.{png,pdf}, fig06..fig14_<case>_{outputs,errors,control}.{png,pdf},
              table1.{md,csv,tex}, table_2x2.{md,csv}, replicas.csv, claims.{md,json}, REPRODUCTION.md
  montecarlo  [DIR ...] [--out reports/montecarlo]
  ablation    NAME [--dir DIR] | --all [--root DIR]  [--out reports/ablations]
  calibration [DIR] [--out reports/calibration.md] [--experiments conf/experiment]
  guard       FRESH_DIR [--committed reports/replicas.csv] [--claims reports/claims.json]
  comparators DIR [--replicas DIR] [--out reports/comparators]: the extended Table 1
  theory      [--paper-cases] [--out FILE] [OVERRIDE ...]: Theorem 1's conditions (no runs read)

Errors in the inputs give one line on stderr and exit status 2 (the guard: 1 when a fresh
number leaves its committed band). `reproduce` writes only into a directory that is new,
empty, or one it wrote before (it lists what it wrote in `.it2exp-report`), so a directory
of other files is never overwritten.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import List, Optional

import numpy as np

import pandas as pd

from . import ReportError, atomic_write_text, cfg_get
from .cells import APPROXIMATORS, CONTROLLERS, cell_name
from .frame import (case_names, cell_runs, cells, channels, config_of, config_value, metric_values,
                    one_config_per_cell, runs, traces_of)
from .render import shown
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


SUBCOMMANDS = ("reproduce", "montecarlo", "ablation", "calibration", "guard", "comparators", "theory")


def _parser() -> argparse.ArgumentParser:
    """The one parser: a subcommand per page, `reproduce` when none is named."""
    from . import ablation, calibration, montecarlo

    shared = argparse.ArgumentParser(add_help=False)
    shared.add_argument("--no-figures", action="store_true", help="write the tables and text only")
    p = argparse.ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="command", metavar="{" + ",".join(SUBCOMMANDS) + "}")
    r = sub.add_parser("reproduce", parents=[shared], help="the paper's Section 5 (the default)")
    r.add_argument("paths", nargs="*", metavar="RUN_OR_SWEEP_DIR",
                   help=f"run or sweep directories (or traces.h5 files); default {DEFAULT_INPUT}")
    r.add_argument("--out", default="reports", help="output directory (default: reports/)")
    r.add_argument("--errata", default="reports/ERRATA.md",
                   help="the errata register REPRODUCTION.md links to (default: reports/ERRATA.md)")
    r.add_argument("--stable-threshold", default=str(STABLE_THRESHOLD), metavar="SPREAD",
                   help="a cell is stable when no replica diverged and every IAE/IAU relative spread "
                        f"(max - min)/|median| over its replicas is below this (> 0; default {STABLE_THRESHOLD:g})")
    m = sub.add_parser("montecarlo", parents=[shared], help="the Monte Carlo page")
    m.add_argument("paths", nargs="*", metavar="DIR", help=f"Monte Carlo directories (default {montecarlo.DEFAULT_INPUT})")
    m.add_argument("--out", default=montecarlo.DEFAULT_OUT, help=f"output directory (default {montecarlo.DEFAULT_OUT})")
    a = sub.add_parser("ablation", parents=[shared], help="an ablation page, or --all of them")
    a.add_argument("name", nargs="?", help=f"one of {', '.join(ablation.ABLATIONS)}")
    a.add_argument("--all", action="store_true", help="every ablation whose sweep exists, and the index")
    a.add_argument("--dir", help="the sweep directory (default experiments/ablations/NAME)")
    a.add_argument("--root", default=ablation.DEFAULT_ROOT, help="where --all looks for the sweeps")
    a.add_argument("--out", default=ablation.DEFAULT_OUT)
    c = sub.add_parser("calibration", help="the calibration page")
    c.add_argument("paths", nargs="*", metavar="DIR", help=f"the grid sweep (default {calibration.DEFAULT_INPUT})")
    c.add_argument("--out", default=calibration.DEFAULT_OUT)
    c.add_argument("--experiments", help="write calibrated_case{1,2,3}.yaml into this directory")
    c.add_argument("--horizons", default=",".join(f"{h:g}" for h in calibration.HORIZONS),
                   help="horizons T to evaluate, comma-separated (default %(default)s)")
    g = sub.add_parser("guard", help="fresh replicas against the committed ones")
    g.add_argument("paths", nargs="+", metavar="FRESH_DIR", help="directories (or traces.h5) of fresh replicas")
    g.add_argument("--committed", default="reports/replicas.csv", help="default: reports/replicas.csv")
    g.add_argument("--claims", default="reports/claims.json",
                   help="committed claim verdicts to compare (default: reports/claims.json; '' to skip)")
    k = sub.add_parser("comparators", parents=[shared], help="the extended Table 1 (make comparators)")
    k.add_argument("paths", nargs="+", metavar="DIR", help="the Monte Carlo cells of every controller")
    k.add_argument("--replicas", nargs="*", metavar="DIR", default=(), help="the same cells as replicas")
    k.add_argument("--out", default="reports/comparators", help="output directory (default reports/comparators)")
    t = sub.add_parser("theory", help="Theorem 1's sufficient conditions for a config, or the paper's cases")
    t.add_argument("overrides", nargs="*", metavar="OVERRIDE", help="Hydra overrides of it2exp-run, e.g. experiment=case2")
    t.add_argument("--paper-cases", action="store_true", help="cases 1-3 in one page (reports/THEORY.md)")
    t.add_argument("--out", help="write the page here (default: print it)")
    return p


def load(paths) -> pd.DataFrame:
    """The runs below `paths` as the paper's pages read them: every dataset verified, one
    config per cell."""
    return one_config_per_cell(runs(paths, check_datasets=True))


def consistency_notes(frame: pd.DataFrame) -> List[str]:
    """Cross-check stored IAE against the trace: which reading (integral or mean) it matches."""
    notes = []
    for key in sorted(cells(frame).index):
        rows = cell_runs(frame, key[0], key[1:])
        ok = rows[rows["status"] == "ok"].iloc[:1]
        if ok.empty:
            continue
        rep = traces_of(ok)[0]
        if len(rep["t"]) < 2:
            continue
        name = "/".join(key)
        stored = metric_values(ok, "IAE", channels(frame, rows))[0]
        if not np.isfinite(stored).all():
            notes.append(f"{name}: run {ok['run_id'].iloc[0]} has no finite stored IAE")
            continue
        e, t = np.abs(rep["y"] - rep["y_ref"]), rep["t"]
        integral = np.sum(0.5 * (e[1:] + e[:-1]) * np.diff(t)[:, None], axis=0)
        span = t[-1] - t[0]
        readings = {"integral": integral, "mean": integral / span if span > 0 else integral}
        match = [k for k, v in readings.items() if np.allclose(stored, v, rtol=0.02, atol=1e-9)]
        declared = cfg_get(config_of(frame, ok["path"].iloc[0]), "errata.metric")
        if not match:
            notes.append(f"{name}: stored IAE {np.round(stored, 4).tolist()} matches neither "
                         f"the trapezoid integral of |e| {np.round(integral, 4).tolist()} nor its time mean")
        elif declared is not None and declared not in match:
            notes.append(f"{name}: config says errata.metric={declared} but the stored IAE "
                         f"matches the {match[0]} reading of the trace")
    return notes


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


def _sources(frame: pd.DataFrame) -> List[str]:
    """One line per cell: the cell, its trace file (relative to the working directory when below it), runs."""
    return [f"{case} {cell_name(a, c)}: `{shown(cell['path'])}` ({cell['ok']}/{cell['runs']} runs ok)"
            for (case, a, c), cell in cells(frame).iterrows()]


def run(paths, out_dir, errata_path, figures: bool = True, backlash_fn=None,
        stable_threshold: float = STABLE_THRESHOLD) -> dict:
    """Build the whole report; returns what was written. Raises ReportError on bad inputs."""
    from . import claims as claims_mod
    from . import markdown, replicas, table1

    threshold = check_threshold(stable_threshold)
    frame = load(paths)
    out = Path(out_dir)
    check_out_dir(out)
    before = {p.name: p.stat().st_mtime_ns for p in out.iterdir() if p.is_file()}
    notes = _grid_notes(frame)
    reps = replicas.write_replicas(frame, out, threshold, table1.VALUE_DECIMALS)
    figs = []
    if figures:
        from . import figures as figures_mod
        figs = figures_mod.write_figures(frame, out, backlash_fn=backlash_fn, reps=reps["replicas"])
        if not any(f["number"] == 1 for f in figs):
            notes.append("Fig. 1 not drawn: it2exp.hysteresis.backlash is not available")
    tables = table1.write_tables(frame, out, reps["replicas"])
    cl = claims_mod.write_claims(frame, out)
    notes += consistency_notes(frame)
    text = markdown.reproduction_markdown(
        out_dir=out,
        table1_md=(out / "table1.md").read_text(encoding="utf-8"),
        table_2x2_md=(out / "table_2x2.md").read_text(encoding="utf-8"),
        claims_md=(out / "claims.md").read_text(encoding="utf-8"),
        replicas_md=reps["markdown"], replicas=list(reps["replicas"].values()),
        figures=figs, sources=_sources(frame),
        errata_path=errata_path, notes=notes)
    atomic_write_text(out / "REPRODUCTION.md", text)
    _record_written(out, before)
    return {"frame": frame, "figures": figs, "tables": tables, "claims": cl, "replicas": reps["replicas"],
            "reproduction": out / "REPRODUCTION.md", "notes": notes}


def _reproduce(args) -> str:
    result = run(args.paths or [DEFAULT_INPUT], args.out, args.errata, figures=not args.no_figures,
                 stable_threshold=args.stable_threshold)
    verdicts = [r["verdict"] for r in result["claims"]["results"]]
    return (f"{len(cells(result['frame']))} cells, {len(result['figures'])} figures, "
            f"{len(verdicts)} claims ({sum(v == 'reproduced' for v in verdicts)} reproduced) -> {args.out}")


def _montecarlo(args) -> str:
    from . import montecarlo

    r = montecarlo.write_report(args.paths or [montecarlo.DEFAULT_INPUT], args.out, figures=not args.no_figures)
    return f"{r['cells']} cells, {len(r['paired'])} paired comparisons -> {r['out']}"


def _ablation(args) -> str:
    from . import ablation

    if args.name:
        r = ablation.write_page(args.name, args.dir, args.out, not args.no_figures)
        return f"{args.name}: {len(r['points'])} points -> {r['page']}"
    r = ablation.write_all(args.root, args.out, not args.no_figures)
    return (f"{len(r['results'])} pages" + (f", not run: {', '.join(r['missing'])}" if r["missing"] else "")
            + f" -> {args.out}")


def _calibration(args) -> str:
    from . import calibration

    try:
        horizons = tuple(float(h) for h in args.horizons.split(","))
    except ValueError:
        raise ReportError(f"--horizons: not a comma-separated list of numbers: {args.horizons!r}") from None
    r = calibration.write(args.paths or [calibration.DEFAULT_INPUT], args.out, args.experiments, horizons)
    b = r["best"]
    return (f"{len(r['runs'])} runs, {len(r['rows'])} combinations; best residual {b['residual']:.4g} "
            f"({calibration.settings_text(b)}) -> {r['page']}")


def _guard(args):
    from . import guard

    found, n_cells = guard.check(args.paths, args.committed, args.claims)
    for line in found:
        print(line)
    return (f"{n_cells} cells against {args.committed}: "
            + (f"{len(found)} violations" if found else "all within their committed bands")), 1 if found else 0


def _comparators(args) -> str:
    from . import comparators

    table = comparators.write(args.paths, args.out, figures=not args.no_figures, replicas=args.replicas)
    return f"{len(table)} cells -> {args.out}"


def _theory(args) -> str:
    from hydra.errors import HydraException

    from ..compose import compose
    from ..config import ConfigError
    from ..control import theory

    try:
        text = (theory.paper_cases_page(args.overrides) if args.paper_cases
                else theory.theory_page(compose(args.overrides)))
    except ConfigError as exc:
        raise ReportError(str(exc)) from None
    except HydraException as exc:  # an unknown option or key, a wrong type: Hydra's message and its cause
        cause = f": {exc.__cause__}" if exc.__cause__ is not None else ""
        raise ReportError(" ".join(f"{exc}{cause}".split())) from None
    if not args.out:
        print(text, end="")
        return "printed"
    atomic_write_text(Path(args.out), text)
    return f"-> {args.out}"


COMMANDS = {"reproduce": _reproduce, "montecarlo": _montecarlo, "ablation": _ablation,
            "calibration": _calibration, "guard": _guard, "comparators": _comparators, "theory": _theory}


def main(argv: Optional[List[str]] = None) -> int:
    """`it2exp-report [SUBCOMMAND] ...`: one line on stdout, or one error line on stderr and 2."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] not in SUBCOMMANDS + ("-h", "--help"):
        argv = ["reproduce"] + argv  # the paper's pages need no subcommand
    parser = _parser()
    args = parser.parse_args(argv)
    if args.command == "ablation" and bool(args.name) == bool(args.all):
        parser.error("ablation: give one ablation NAME or --all")
    prog = PROG if args.command == "reproduce" else f"{PROG} {args.command}"
    try:
        said = COMMANDS[args.command](args)
    except ReportError as exc:
        print(f"{prog}: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    except OSError as exc:  # writing the outputs (a full disk, a directory made read-only meanwhile)
        where = f"--out {args.out}: " if hasattr(args, "out") else ""
        print(f"{prog}: error: {where}{exc.strerror or exc}{f' ({exc.filename})' if exc.filename else ''}",
              file=sys.stderr)
        return 2
    text, code = said if isinstance(said, tuple) else (said, 0)
    print(f"{prog}: {text}")
    return code


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
