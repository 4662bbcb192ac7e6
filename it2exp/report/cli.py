"""`it2exp-report [SUBCOMMAND] ...`: the report pages from trace files; it never simulates.

A subcommand per module of this package that names a `PAGE` (a `Page`: command, order, help,
arguments) and `main(args)`; without one, `reproduce`. Bad input: one line on stderr
and exit 2 (the guard: 1 when a fresh number leaves its band). Every page writes through `output`.
"""
from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys
from typing import Dict, List, Optional

from . import ReportError

PROG = "it2exp-report"
DEFAULT = "reproduce"


def pages() -> Dict[str, object]:
    """{command: module} of every page module of the package, in their ORDER."""
    from .. import report

    found = [importlib.import_module(f"{report.__name__}.{m.name}") for m in pkgutil.iter_modules(report.__path__)]
    return {m.PAGE.command: m for m in sorted((m for m in found if hasattr(m, "PAGE")), key=lambda m: m.PAGE.order)}


def main(argv: Optional[List[str]] = None) -> int:
    """`it2exp-report [SUBCOMMAND] ...`: one line on stdout, or one error line on stderr and 2."""
    argv = list(sys.argv[1:] if argv is None else argv)
    modules = pages()
    if not argv or argv[0] not in (*modules, "-h", "--help"):
        argv = [DEFAULT] + argv  # the paper's pages need no subcommand
    parser = argparse.ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", metavar="{" + ",".join(modules) + "}")
    for name, module in modules.items():
        p = sub.add_parser(name, help=module.PAGE.help, description=module.__doc__.split("\n\n")[0])
        for names, options in module.PAGE.arguments:
            p.add_argument(*names, **options)
    args = parser.parse_args(argv)
    prog = PROG if args.command == DEFAULT else f"{PROG} {args.command}"
    try:
        said = modules[args.command].main(args)
    except ReportError as exc:
        print(f"{prog}: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    except OSError as exc:  # writing the outputs (a full disk, a directory made read-only meanwhile)
        where = f"--out {args.out}: " if getattr(args, "out", None) else ""
        print(f"{prog}: error: {where}{exc.strerror or exc}{f' ({exc.filename})' if exc.filename else ''}",
              file=sys.stderr)
        return 2
    text, code = said if isinstance(said, tuple) else (said, 0)
    print(f"{prog}: {text}")
    return code


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
