"""Table 1 (ours beside the paper's) and the full 2x2 tables (approximator x controller).

Values are the median over a cell's `ok` runs (its replicas, see `replicas`) of the per-run
attributes the runner stored (`IAE` (m,), `IAU` (m,), `IAE_mean`, `IAU_mean`, `RMSE`,
`max_err_last5`). Diverged runs are left out of the median and counted in the "runs ok" column.

Stable cells (replicas agree to the stable threshold) print the median as their value.
Erratic cells print the median marked with ERRATIC_MARK, its p5-p95 band over the replicas,
and no more digits than the band's width supports (`replicas.band_decimals`): their last
digit is that of the band's width to two significant digits, as one sample of such a loop is
no better than that.

Rounding (fixed, so reruns on the same traces give byte-identical files): measured values
to VALUE_DECIMALS = 3 decimal places (fewer for erratic cells), ratios ours/paper to
RATIO_DECIMALS = 2 decimal places (fewer where the value has fewer significant digits),
the paper's values exactly as printed.
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Dict, List, Optional

import numpy as np

import pandas as pd

from . import paper_values, replicas as replicas_mod
from .cells import (APPROXIMATORS, CONTROLLERS, PAIR, SIDE_LABEL, SIDES, case_number, metric_column, side_of,
                    split_metric_column, table_columns as metric_columns)
from .frame import CELL, case_names, cell_runs, channels, reading, table_values
from .render import fixed, table

VALUE_DECIMALS = 3
RATIO_DECIMALS = 2
ERRATIC_MARK = "†"
ERRATIC_MARK_TEX = "$^\\dagger$"
MISSING_TEX = "--"
ROUNDING_NOTE = (f"Measured values rounded to {VALUE_DECIMALS} decimal places (erratic cells: to the last "
                 f"digit of their p5-p95 band's width to 2 significant digits), ratios ours/paper to {RATIO_DECIMALS}; paper values as printed.")
ERRATIC_NOTE = (f"{ERRATIC_MARK} erratic cell: its replicas (x(0) moved by ~1e-12) disagree by more than "
                "the stable threshold, or some diverged; the value is their median, [p5, p95] their band, "
                "and the runs column counts the ok replicas.")


def ratio(ours: Optional[float], paper: Optional[float]) -> Optional[float]:
    if ours is None or paper is None or paper == 0 or math.isnan(ours):
        return None
    return ours / paper


def ratio_decimals(value_decimals: int, paper: Optional[float]) -> int:
    """Decimals of ours/paper that carry no more relative precision than ours printed with
    `value_decimals`: a unit 10^-d of ours is 10^-d / paper of the ratio."""
    if value_decimals >= VALUE_DECIMALS or not paper:
        return RATIO_DECIMALS
    return int(min(RATIO_DECIMALS, max(0, value_decimals + math.floor(math.log10(abs(paper))))))


def value_text(v: dict, mark: str = ERRATIC_MARK) -> str:
    """A measured value for Markdown/TeX: the median, and for an erratic cell its mark and band."""
    text = fixed(v["ours"], v["decimals"])
    if text and v["band"] is not None:
        lo, hi = (fixed(b, v["decimals"]) for b in v["band"])
        text += f"{mark} [{lo}, {hi}]"
    return text


def _measured(samples: Optional[np.ndarray], klass: Optional[str]) -> dict:
    """{ours, decimals, band} of one column from a cell's ok-run samples (None: no value)."""
    if samples is None or not len(samples):
        return {"ours": None, "decimals": VALUE_DECIMALS, "band": None}
    d = replicas_mod.display(samples, klass, VALUE_DECIMALS)
    return {"ours": d["median"], "decimals": d["decimals"], "band": d["band"]}


def _klass(reps: dict, rows: Optional[pd.DataFrame]) -> Optional[str]:
    rep = reps.get(tuple(rows.iloc[0][CELL])) if rows is not None else None
    return rep.klass if rep is not None else None


def _cell(frame: pd.DataFrame, case, pair) -> Optional[pd.DataFrame]:
    """A cell's runs, None when it has none."""
    rows = cell_runs(frame, case, pair)
    return None if rows.empty else rows


def _split(col: str):
    """(`IAE`, 0) from `IAE_1`: the metric and its 0-based channel."""
    kind, channel = split_metric_column(col)
    return kind, channel - 1


def _pair_m(frame: pd.DataFrame) -> int:
    in_pair = [side_of(a, c) is not None for a, c in zip(frame["approximator"], frame["controller"])]
    ms = [channels(frame, rows) for _, rows in frame[in_pair].groupby(CELL)]
    return max(ms) if ms else 2


# --------------------------------------------------------------------------- Table 1
def table1_rows(frame: pd.DataFrame, reps: dict) -> List[dict]:
    """One dict per (case, side): ours (median, decimals, band), paper (printed), ratio per metric
    column; raw floats. `reps`: the cells' `replicas.Replicas` by cell key."""
    cols = metric_columns(_pair_m(frame))
    numbers = {case_number(c) for c in frame["case"].unique()} - {None}
    rows = []
    for case in sorted(set(paper_values.CASES) | numbers):
        for side in SIDES:
            cell = _cell(frame, case, PAIR[side])
            klass = _klass(reps, cell)
            values = _values(frame, cell, klass, [(c, *_split(c)) for c in cols])
            for col, v in values.items():
                paper = paper_values.value(case, side, col)
                v.update(paper=paper, paper_printed=paper_values.printed(case, side, col),
                         ratio=ratio(v["ours"], paper), ratio_decimals=ratio_decimals(v["decimals"], paper))
            rows.append({"case": case, "side": side, "cell": cell, "klass": klass, "values": values})
    return rows


def _counts(cell: Optional[pd.DataFrame], klass: Optional[str]) -> dict:
    """A cell's ok and total runs, diverged share and class, as the CSVs ("csv") and the
    Markdown tables ("runs", "replicas") print them; None/"" for a cell without runs."""
    ok = None if cell is None else int((cell["status"] == "ok").sum())
    return {"runs_ok": "" if cell is None else ok, "runs_total": "" if cell is None else len(cell),
            "class": klass or "", "diverged_share": "" if cell is None else f"{(len(cell) - ok) / len(cell):.4g}",
            "runs": None if cell is None else f"{ok}/{len(cell)}",
            "replicas": f"{klass} {ERRATIC_MARK}" if klass == replicas_mod.ERRATIC else klass}


def _csv_head(cell: Optional[pd.DataFrame], klass: Optional[str]) -> dict:
    return {k: v for k, v in _counts(cell, klass).items() if k not in ("runs", "replicas")}


def _csv_value(col: str, v: dict) -> dict:
    """A measured column for CSV: the median and, for an erratic cell, its p5 and p95."""
    band = [fixed(b, v["decimals"]) for b in v["band"]] if v["band"] is not None else ["", ""]
    return {col: fixed(v["ours"], v["decimals"]), f"{col}_p5": band[0], f"{col}_p95": band[1]}


def table1_frame(rows: List[dict], form: str) -> pd.DataFrame:
    """Table 1 as `form` prints it: "csv" (a column per number), "md" or "tex" (values with their band)."""
    out = []
    for r in rows:
        cell, (approx, ctrl) = r["cell"], PAIR[r["side"]]
        line = {"case": r["case"], "controller": SIDE_LABEL[r["side"]]}
        if form == "csv":
            line.update(approximator_kind=approx, controller_kind=ctrl, **_csv_head(cell, r["klass"]))
        else:
            line.update({"Case": line.pop("case"), "Controller": line.pop("controller"),
                         "Runs ok": _counts(cell, r["klass"])["runs"]})
            if form == "md":
                line["Replicas"] = _counts(cell, r["klass"])["replicas"]
        for col, v in r["values"].items():
            ratio = fixed(v["ratio"], v["ratio_decimals"])
            if form == "csv":
                line.update({**_csv_value(col, v), f"{col}_paper": v["paper_printed"] or "", f"{col}_ratio": ratio})
            elif form == "md":
                line.update({f"{col} ours": value_text(v), f"{col} paper": v["paper_printed"], f"{col} ours/paper": ratio})
            else:
                kind, i = _split(col)
                head = f"{kind}$_{{{i + 1}}}$"
                line.update({(head, "ours"): value_text(v, ERRATIC_MARK_TEX), (head, "paper"): v["paper_printed"],
                             (head, "ratio"): ratio})
        out.append(line)
    return pd.DataFrame(out)


def table1_markdown(rows: List[dict], reading: str = "integral") -> str:
    frame = table1_frame(rows, "md")
    text = table(frame, "llrl" + "r" * (frame.shape[1] - 4))
    if any(r["klass"] == replicas_mod.ERRATIC for r in rows):
        text += "\n" + ERRATIC_NOTE + "\n"
    return text + ("\nType-1 = approximator `type1` + controller `baseline` (our reading of [24]); "
                   "Type-2 = approximator `it2` + controller `iait2f`. Ours = median over the ok runs of "
                   f"the per-run IAE/IAU stored in `traces.h5`, in the `{reading}` reading (config "
                   "`errata.metric`, errata item 8: integral over the run, or its time mean). " + ROUNDING_NOTE + "\n")


def table1_latex(rows: List[dict]) -> str:
    frame = table1_frame(rows, "tex")
    frame.columns = pd.MultiIndex.from_tuples([c if isinstance(c, tuple) else (c, "") for c in frame.columns])
    tex = frame.astype(object).where(frame.notna() & (frame != ""), MISSING_TEX).to_latex(
        index=False, column_format="llr" + "r" * (frame.shape[1] - 3), multicolumn_format="c")
    # a rule under each metric's three columns (booktabs), which to_latex does not draw
    rules = " ".join(f"\\cmidrule(lr){{{k}-{k + 2}}}" for k in range(4, frame.shape[1] + 1, 3))
    tex = tex.replace("\\\\\n", f"\\\\\n{rules}\n", 1)  # after the header's first row
    return (f"% Generated by it2exp-report from traces.h5; do not edit. Needs \\usepackage{{booktabs}}.\n% {ROUNDING_NOTE}\n"
            + f"% {ERRATIC_NOTE}\n".replace(ERRATIC_MARK, "dagger:") + tex)


# --------------------------------------------------------------------------- 2x2
EXTRAS = ("RMSE", "max_err_last5")  # stored per run, scalar or per output


def table_2x2_rows(frame: pd.DataFrame) -> List[dict]:
    rows = []
    for case_name in case_names(frame):
        for approx in APPROXIMATORS:
            for ctrl in CONTROLLERS:
                rows.append({"case": case_name, "approximator": approx, "controller": ctrl,
                             "side": side_of(approx, ctrl), "cell": _cell(frame, case_name, (approx, ctrl))})
    return rows


def _2x2_cols(frame: pd.DataFrame) -> List[tuple]:
    """(column name, metric, 0-based channel or None) for the 2x2 tables: a metric stored per
    output gets a column per channel (when m > 1), a scalar one a single column."""
    ms = [channels(frame, rows) for _, rows in frame.groupby(CELL)]
    m = max(ms) if ms else 2
    cols = [(c, *_split(c)) for c in metric_columns(m)]
    for name in EXTRAS:
        if m > 1 and metric_column(name, 1) in frame.columns:
            cols += [(metric_column(name, i + 1), name, i) for i in range(m)]
        else:
            cols.append((name, name, None))
    return cols


def _values(frame: pd.DataFrame, cell: Optional[pd.DataFrame], klass: Optional[str],
                cols: List[tuple]) -> Dict[str, dict]:
    """Per column {ours, decimals, band} over the cell's ok runs (Table 1's columns and the 2x2's,
    RMSE and max_err_last5 too)."""
    out = {}
    ok = cell[cell["status"] == "ok"] if cell is not None else None
    for col, attr, i in cols:
        if ok is None or ok.empty or (i is not None and i >= channels(frame, cell)):
            samples = None
        elif attr in ("IAE", "IAU"):
            samples = table_values(frame, cell, attr)[:, i]
        elif i is None:  # a scalar metric, or the one channel of a single-output plant
            samples = ok.reindex(columns=[attr if attr in ok.columns else metric_column(attr, 1)]) \
                .to_numpy(dtype=float).ravel()
        else:
            samples = ok[col].to_numpy(dtype=float)
        out[col] = _measured(samples, klass)
    return out


def _readings(frame: pd.DataFrame) -> str:
    return ", ".join(sorted({reading(frame, rows) for _, rows in frame.groupby(CELL)})) or "integral"


def table_2x2_frame(frame: pd.DataFrame, reps: dict, form: str) -> pd.DataFrame:
    """The 2x2 tables of every case as `form` ("csv" or "md") prints them."""
    cols, out = _2x2_cols(frame), []
    for r in table_2x2_rows(frame):
        cell = r["cell"]
        klass = _klass(reps, cell)
        vals = _values(frame, cell, klass, cols)
        if form == "csv":
            line = {"case": r["case"], "approximator": r["approximator"], "controller": r["controller"],
                    "paper_pair": SIDE_LABEL.get(r["side"], ""), **_csv_head(cell, klass)}
            for c in cols:
                line.update(_csv_value(c[0], vals[c[0]]))
        else:
            line = {"case": r["case"], "approximator": f"`{r['approximator']}`", "controller": f"`{r['controller']}`",
                    "paper pair": SIDE_LABEL.get(r["side"], ""), "runs ok": _counts(cell, klass)["runs"],
                    "replicas": _counts(cell, klass)["replicas"], "erratic": klass == replicas_mod.ERRATIC,
                    **{c[0]: value_text(vals[c[0]]) for c in cols}}
        out.append(line)
    return pd.DataFrame(out)


def table_2x2_markdown(frame: pd.DataFrame, reps: dict) -> str:
    shown = table_2x2_frame(frame, reps, "md")
    parts = [f"### {case}\n\n" + table(g.drop(columns=["case", "erratic"]), "lllrl" + "r" * (g.shape[1] - 7))
             for case, g in shown.groupby("case", sort=False)]
    if shown["erratic"].any():
        parts.append(ERRATIC_NOTE + "\n")
    parts.append(f"Median over the ok runs of each cell's stored metrics; IAE/IAU in the `{_readings(frame)}` "
                 f"reading (config `errata.metric`). Values rounded to {VALUE_DECIMALS} decimal places "
                 "(erratic cells: to the last digit of their p5-p95 band's width to 2 significant digits).\n")
    return "\n".join(parts)


# --------------------------------------------------------------------------- write
def write_tables(frame: pd.DataFrame, out_dir, files: dict, reps: Optional[dict] = None) -> Dict[str, str]:
    """Table 1 and the 2x2 tables into `files` (path: text), and by name; `reps` the cells'
    replica classes (classified here if None)."""
    out = Path(out_dir)
    reps = replicas_mod.classify_all(frame) if reps is None else reps
    rows = table1_rows(frame, reps)
    tables = {
        "table1.md": table1_markdown(rows, _readings(frame)),
        "table1.csv": table1_frame(rows, "csv").to_csv(index=False),
        "table1.tex": table1_latex(rows),
        "table_2x2.md": table_2x2_markdown(frame, reps),
        "table_2x2.csv": table_2x2_frame(frame, reps, "csv").to_csv(index=False),
    }
    for name, text in tables.items():
        files[out / name] = text
    return tables
