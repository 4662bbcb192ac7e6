"""The pages' shared renderers: one number format, one mark for a missing value, one table writer.

Numbers print as text through `fixed` (decimal places) or `sig` (significant digits); both
give "" for a missing value (None, NaN) and "inf"/"-inf" for infinities. A CSV keeps "" for
missing; a Markdown table prints every empty cell as MISSING, the one mark of the pages.
"""
from __future__ import annotations

import csv
import io
import math
from pathlib import Path
from typing import Iterable, Optional, Sequence

MISSING = "—"
MISSING_TEX = "--"
PNG_DPI = 120
TEMPLATES = Path(__file__).with_name("templates")


def _missing(x) -> bool:
    return x is None or (isinstance(x, float) and math.isnan(x))


def _special(x) -> Optional[str]:
    """The text of a value that is not a finite number ("" when missing), else None."""
    if x is None or math.isnan(float(x)):
        return ""
    if math.isinf(float(x)):
        return "inf" if float(x) > 0 else "-inf"
    return None


def fixed(x, decimals: int) -> str:
    """x to `decimals` decimal places (negative: rounded to tens, hundreds, ...)."""
    special = _special(x)
    if special is not None:
        return special
    return f"{round(float(x), decimals) + 0.0:.{max(decimals, 0)}f}"


def sig(x, digits: int = 4) -> str:
    """x to `digits` significant digits (%g)."""
    special = _special(x)
    return f"{float(x):.{digits}g}" if special is None else special


def pct(x) -> str:
    """A share as a percentage with one decimal."""
    special = _special(x)
    return f"{100 * float(x):.1f} %" if special is None else special


def interval(lo, hi, text=sig, *args) -> str:
    """`[lo, hi]` with both ends printed by `text`; "" when either is missing."""
    if _missing(lo) or _missing(hi):
        return ""
    return f"[{text(lo, *args)}, {text(hi, *args)}]"


def _md_cell(value) -> str:
    text = "" if value is None else str(value)
    return (text or MISSING).replace("|", "\\|").replace("\n", " ")


def md_table(headers: Sequence[str], rows: Iterable[Sequence], align: Optional[Sequence[str]] = None) -> str:
    """A GitHub-flavoured Markdown table, empty cells printed as MISSING. `align` per column: 'l' | 'r' | 'c'."""
    headers = [_md_cell(h) for h in headers]
    rows = [[_md_cell(c) for c in row] for row in rows]
    align = list(align or ["l"] * len(headers))
    rule = {"l": ":---", "r": "---:", "c": ":---:"}
    lines = ["| " + " | ".join(headers) + " |",
             "| " + " | ".join(rule[a] for a in align) + " |"]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines) + "\n"


def csv_text(headers: Sequence[str], rows: Iterable[Sequence]) -> str:
    """CSV with "" for a missing value."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(headers)
    for row in rows:
        w.writerow(["" if _missing(c) else c for c in row])
    return buf.getvalue()


_TEX_ESCAPES = {"&": r"\&", "%": r"\%", "$": r"\$", "#": r"\#", "_": r"\_",
                "{": r"\{", "}": r"\}", "~": r"\textasciitilde{}", "^": r"\textasciicircum{}"}


def tex_escape(text: str) -> str:
    return "".join(_TEX_ESCAPES.get(ch, ch) for ch in str(text))


def png(fig, dpi: int = PNG_DPI) -> bytes:
    """A matplotlib figure as PNG bytes without the software tag (reruns give the same bytes)."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, metadata={"Software": None})
    return buf.getvalue()


def shown(p) -> str:
    """A path relative to the working directory when below it (as the pages cite their sources)."""
    p = Path(p)
    try:
        return p.resolve().relative_to(Path.cwd().resolve()).as_posix()
    except ValueError:
        return p.as_posix()


def render(template: str, **values) -> str:
    """templates/<template> (Jinja2) filled with `values`; an undefined name is an error."""
    import jinja2

    env = jinja2.Environment(loader=jinja2.FileSystemLoader(TEMPLATES), keep_trailing_newline=False,
                             undefined=jinja2.StrictUndefined)
    return env.get_template(template).render(**values)
