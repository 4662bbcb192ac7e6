"""Table 1 of the paper (Sec. 5.4), "Quantitative comparisons of proposed IAT2F controller with the
type-1 method of [24]", exactly as printed ("61", "62.0": the paper's own precision)."""
from __future__ import annotations

from .cells import table_columns

COLUMNS = tuple(table_columns(2))
TABLE1_PRINTED = {  # case -> side -> printed strings in COLUMNS order
    1: {"type-1": ("0.17", "0.19", "63.7", "31.7"), "type-2": ("0.14", "0.16", "61", "30")},
    2: {"type-1": ("0.22", "0.76", "66.7", "32.7"), "type-2": ("0.15", "0.18", "62.0", "30.5")},
    3: {"type-1": ("0.38", "1.99", "71.9", "35.9"), "type-2": ("0.17", "0.21", "62.6", "30.8")},
}
TABLE1 = {case: {side: dict(zip(COLUMNS, map(float, row))) for side, row in sides.items()}
          for case, sides in TABLE1_PRINTED.items()}  # case -> side -> column -> value
CASES = tuple(sorted(TABLE1))
FIGURES = {1: (6, 7, 8), 2: (9, 10, 11), 3: (12, 13, 14)}  # case -> (outputs, errors, controls) figures


def value(case: int, side: str, column: str):
    """The published value, or None when the paper has no such entry."""
    return TABLE1.get(case, {}).get(side, {}).get(column)


def printed(case: int, side: str, column: str):
    row = TABLE1_PRINTED.get(case, {}).get(side)
    return row[COLUMNS.index(column)] if row is not None and column in COLUMNS else None
