"""What the pages share: one number format, one mark for a missing value, tables by pandas, templates.

`fixed` and `sig` give "" for a missing value and "inf"/"-inf" for infinities; an empty table
cell prints as MISSING."""
from __future__ import annotations

import io
import math
from pathlib import Path

import pandas as pd

MISSING = "—"
PNG_DPI = 120
TEMPLATES = Path(__file__).with_name("templates")
ALIGN = {"l": "left", "r": "right", "c": "center"}


def _special(x):
    """The text of a value that is not a finite number ("" when missing), else None."""
    if x is None or math.isnan(float(x)):
        return ""
    return ("inf" if float(x) > 0 else "-inf") if math.isinf(float(x)) else None


def fixed(x, decimals: int) -> str:
    """x to `decimals` decimal places (negative: rounded to tens, hundreds, ...)."""
    return _special(x) if _special(x) is not None else f"{round(float(x), decimals) + 0.0:.{max(decimals, 0)}f}"


def sig(x, digits: int = 4) -> str:
    """x to `digits` significant digits (%g)."""
    return _special(x) if _special(x) is not None else f"{float(x):.{digits}g}"


def pct(x) -> str:
    """A share as a percentage with one decimal."""
    return _special(x) if _special(x) is not None else f"{100 * float(x):.1f} %"


def interval(lo, hi, text=sig, *args) -> str:
    """`[lo, hi]` with both ends printed by `text`; "" when either is missing."""
    return "" if "" in (_special(lo), _special(hi)) else f"[{text(lo, *args)}, {text(hi, *args)}]"


def with_interval(row, key: str, digits: int = 4, ends=("_low", "_high")) -> str:
    """row[key] and its interval [row[key + ends[0]], row[key + ends[1]]], each to `digits` significant digits."""
    return f"{sig(row[key], digits)} {interval(row[key + ends[0]], row[key + ends[1]], sig, digits)}"


def table(frame: pd.DataFrame, align: str = "") -> str:
    """`frame` as a GitHub Markdown table; `align`: a letter per column, l | r | c (default l)."""
    def cell(v) -> str:
        text = "" if v is None or (isinstance(v, float) and math.isnan(v)) else str(v).strip()
        return text.replace("|", "\\|").replace("\n", " ") or MISSING
    shown = frame.astype(object).map(cell).rename(columns=cell)
    return shown.to_markdown(index=False, disable_numparse=True,
                             colalign=[ALIGN[a] for a in align.ljust(frame.shape[1], "l")]) + "\n"


def png(fig, dpi: int = PNG_DPI) -> bytes:
    """A matplotlib figure as PNG bytes without the software tag (reruns give the same bytes)."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, metadata={"Software": None})
    return buf.getvalue()


def plain_log_ticks(ax) -> None:
    """A log y axis labelled in plain numbers (0.5, 2, 50, not 5e-1), minor ticks at 2 and 5 only
    (every minor tick labelled would overprint its neighbours)."""
    from matplotlib.ticker import FuncFormatter, LogLocator

    ax.yaxis.set_minor_locator(LogLocator(subs=(2.0, 5.0)))
    ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    ax.yaxis.set_minor_formatter(ax.yaxis.get_major_formatter())
    ax.tick_params(axis="y", which="both", labelsize=7)


def shown(p) -> str:
    """A path relative to the working directory when below it (as the pages cite their sources)."""
    try:
        return Path(p).resolve().relative_to(Path.cwd().resolve()).as_posix()
    except ValueError:
        return Path(p).as_posix()


def render(template: str, **values) -> str:
    """templates/<template> (Jinja2) filled with `values`; an undefined name is an error."""
    import jinja2

    env = jinja2.Environment(loader=jinja2.FileSystemLoader(TEMPLATES), undefined=jinja2.StrictUndefined)
    env.filters["table"] = table
    return env.get_template(template).render(**values)
