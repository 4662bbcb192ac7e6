"""How the report names things: the cells, the paper's pair, the cases and the metric columns.

A cell is (case, approximator, controller). The paper compares two of the four
(approximator, controller) cells of a case (reports/ERRATA.md, item 9):

  type-1 = approximator `type1` + controller `baseline`  (our reading of [24])
  type-2 = approximator `it2`   + controller `iait2f`    (the paper's IAIT2F)

Every page takes these names from here, so that one study's tables, figures and CSV headers
agree with another's.
"""
from __future__ import annotations

import re
from typing import Optional

from ..metrics import metric_column, split_metric_column  # noqa: F401  (re-exported: the pages' names)

TYPE1 = ("type1", "baseline")
TYPE2 = ("it2", "iait2f")
#: The paper's pair, keyed by the side label used in figures and tables.
PAIR = {"type-1": TYPE1, "type-2": TYPE2}
SIDES = tuple(PAIR)
SIDE_LABEL = {"type-1": "Type-1", "type-2": "Type-2"}
APPROXIMATORS = ("it2", "type1")
CONTROLLERS = ("iait2f", "baseline")
#: The four (approximator, controller) cells of a case, in the order the studies list them:
#: the paper's type-1 first, each factor changed alone, the paper's type-2 last.
CELLS = (TYPE1, ("type1", "iait2f"), ("it2", "baseline"), TYPE2)


_CASE_RE = re.compile(r"case[\s_-]*(\d+)", re.IGNORECASE)


def case_number(name: str) -> Optional[int]:
    """The paper's case number when a config name says `case<N>` (any case), else None."""
    m = _CASE_RE.search(str(name))
    return int(m.group(1)) if m else None


def side_of(approximator: str, controller: str) -> Optional[str]:
    """'type-1' or 'type-2' for the paper's pair, None for the other two cells."""
    return next((s for s, pair in PAIR.items() if pair == (approximator, controller)), None)


def cell_name(approximator: str, controller: str) -> str:
    """`approximator+controller`, as the pages print a cell."""
    return f"{approximator}+{controller}"


def table_columns(m: int) -> list:
    """Table 1's columns for m outputs: IAE_1..IAE_m, IAU_1..IAU_m."""
    return [metric_column(kind, i + 1) for kind in ("IAE", "IAU") for i in range(m)]
