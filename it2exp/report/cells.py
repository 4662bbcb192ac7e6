"""How the pages name the cells (case, approximator, controller), the paper's pair and the metric
columns; the pair is our reading of the paper (reports/ERRATA.md, item 9; docs/report-paper.md)."""
from __future__ import annotations

import re
from typing import Optional

from ..metrics import metric_column, split_metric_column  # noqa: F401  (re-exported: the pages' names)

TYPE1 = ("type1", "baseline")  # our reading of [24]
TYPE2 = ("it2", "iait2f")  # the paper's IAIT2F
PAIR = {"type-1": TYPE1, "type-2": TYPE2}  # keyed by the side label of figures and tables
SIDES = tuple(PAIR)
SIDE_LABEL = {"type-1": "Type-1", "type-2": "Type-2"}
APPROXIMATORS = ("it2", "type1")
CONTROLLERS = ("iait2f", "baseline")
# the order the studies list a case's four cells: the paper's type-1, each factor changed alone, type-2
CELLS = (TYPE1, ("type1", "iait2f"), ("it2", "baseline"), TYPE2)


def case_number(name: str) -> Optional[int]:
    """The paper's case number when a config name says `case<N>` (any case), else None."""
    m = re.search(r"case[\s_-]*(\d+)", str(name), re.IGNORECASE)
    return int(m.group(1)) if m else None


def side_of(approximator: str, controller: str) -> Optional[str]:
    """'type-1' or 'type-2' for the paper's pair, None for the other two cells."""
    return next((s for s, pair in PAIR.items() if pair == (approximator, controller)), None)


def cell_name(approximator: str, controller: str) -> str:
    return f"{approximator}+{controller}"


def table_columns(m: int) -> list:
    """Table 1's columns for m outputs: IAE_1..IAE_m, IAU_1..IAU_m."""
    return [metric_column(kind, i + 1) for kind in ("IAE", "IAU") for i in range(m)]
