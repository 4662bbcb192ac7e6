"""REPRODUCTION.md: templates/reproduction.md.j2 filled with the tables, figures and notes."""
from __future__ import annotations

import os
from pathlib import Path
from typing import List, Optional

from .render import render


def _rel(target, start) -> str:
    return Path(os.path.relpath(Path(target).resolve(), Path(start).resolve())).as_posix()


def reproduction_markdown(*, out_dir, table1_md: str, table_2x2_md: str, claims_md: str,
                          figures: List[dict], sources: List[str], errata_path, notes: List[str],
                          replicas_md: str = "", replicas: Optional[list] = None) -> str:
    """REPRODUCTION.md. `figures`: dicts with keys number, title, png, pdf; `replicas`: the
    cells' `replicas.Replicas`, `replicas_md` their table."""
    replicas = replicas or []
    runs = sorted({r.runs for r in replicas})
    moves = sorted({r.x0_move for r in replicas if r.runs > 1})
    count = {k: sum(r.klass == k for r in replicas) for k in ("stable", "erratic", "single")}
    return render(
        "reproduction.md.j2", errata=_rel(errata_path, out_dir),
        findings=_rel(Path(errata_path).with_name("FINDINGS.md"), out_dir), notes=notes, replicas=bool(replicas),
        runs=(f"{runs[0]}" if len(runs) == 1 else f"{runs[0]}-{runs[-1]}") if runs else "",
        moves=", ".join(f"{m:g}" for m in moves), n_stable=count["stable"], n_erratic=count["erratic"],
        n_single=count["single"], unmoved=0.0 in moves, replicas_md=replicas_md, table1_md=table1_md,
        figures=[{"title": f["title"], "png": _rel(f["png"], out_dir), "pdf": _rel(f["pdf"], out_dir)} for f in figures],
        table_2x2_md=table_2x2_md, claims_md=claims_md, sources=sources)
