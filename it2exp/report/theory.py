"""`it2exp-report theory [--paper-cases] [--out FILE] [--config-dir DIR] [OVERRIDE ...]`: Theorem 1's conditions.

Theorem 1's sufficient conditions (it2exp.control.theory) from the configs alone; no runs are read.
"""
from __future__ import annotations

from pathlib import Path

from . import Page, ReportError, arg
from .output import Output


PAGE = Page("theory", 60, "Theorem 1's sufficient conditions for a config, or the paper's cases", (
    arg("overrides", nargs="*", metavar="OVERRIDE",
        help="Hydra overrides of it2exp-run, e.g. experiment=case2"),
    arg("--paper-cases", action="store_true", help="cases 1-3 in one page (reports/THEORY.md)"),
    arg("--out", help="write the page here (default: print it)"),
    arg("--config-dir", action="append", default=[], metavar="DIR",
        help="a config directory of yours, added to conf/ (as it2exp-run --config-dir adds it)")))


def _page(args) -> str:
    from hydra.errors import HydraException

    from ..compose import compose
    from ..config import ConfigError
    from ..control import theory

    try:
        return (theory.paper_cases_page(args.overrides, args.config_dir) if args.paper_cases
                else theory.theory_page(compose(args.overrides, args.config_dir)))
    except ConfigError as exc:
        raise ReportError(str(exc)) from None
    except HydraException as exc:  # an unknown option or key, a wrong type: Hydra's message and its cause
        cause = f": {exc.__cause__}" if exc.__cause__ is not None else ""
        raise ReportError(" ".join(f"{exc}{cause}".split())) from None


def main(args) -> str:
    """The page printed, or written to --out (a file the report wrote before, or a new one)."""
    if not args.out:
        print(_page(args), end="")
        return "printed"
    with Output(files=[args.out]) as output:
        output.publish({Path(args.out): _page(args)})
    return f"-> {args.out}"
