"""Table 1 of the paper, exactly as printed (Sec. 5.4).

"Table 1 Quantitative comparisons of proposed IAT2F controller with the type-1 method of [24]"

The printed strings are kept (e.g. "61", "62.0") so the report shows the paper's own
precision; `TABLE1` holds the same numbers as floats.
"""
from __future__ import annotations

from typing import Dict, Tuple

from .cells import table_columns

COLUMNS: Tuple[str, ...] = tuple(table_columns(2))

#: case -> side -> printed strings in COLUMNS order
TABLE1_PRINTED: Dict[int, Dict[str, Tuple[str, ...]]] = {
    1: {"type-1": ("0.17", "0.19", "63.7", "31.7"),
        "type-2": ("0.14", "0.16", "61", "30")},
    2: {"type-1": ("0.22", "0.76", "66.7", "32.7"),
        "type-2": ("0.15", "0.18", "62.0", "30.5")},
    3: {"type-1": ("0.38", "1.99", "71.9", "35.9"),
        "type-2": ("0.17", "0.21", "62.6", "30.8")},
}

#: case -> side -> column -> value
TABLE1: Dict[int, Dict[str, Dict[str, float]]] = {
    case: {side: dict(zip(COLUMNS, map(float, row))) for side, row in sides.items()}
    for case, sides in TABLE1_PRINTED.items()
}

CASES = tuple(sorted(TABLE1))
FIGURES = {  # case -> (outputs, errors, control signals) figure numbers in the paper
    1: (6, 7, 8),
    2: (9, 10, 11),
    3: (12, 13, 14),
}


def value(case: int, side: str, column: str):
    """The published value, or None when the paper has no such entry."""
    return TABLE1.get(case, {}).get(side, {}).get(column)


def printed(case: int, side: str, column: str):
    row = TABLE1_PRINTED.get(case, {}).get(side)
    if row is None or column not in COLUMNS:
        return None
    return row[COLUMNS.index(column)]
