"""Table 1 (ours beside the paper's) and the full 2x2 tables (approximator x controller).

A value is the median over a cell's ok runs (its replicas) of a stored per-run metric; an erratic
cell adds its p5-p95 band and prints no more digits than the band supports. Rounding is fixed so
that reruns on the same traces give byte-identical files (docs/report-paper.md, "Table 1").
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Dict, List, Optional

import pandas as pd

from . import paper_values, replicas as replicas_mod
from .cells import (APPROXIMATORS, CONTROLLERS, PAIR, SIDE_LABEL, SIDES, case_number, metric_column, side_of,
                    split_metric_column, table_columns as metric_columns)
from .frame import CELL, case_names, cell_runs, channels, reading, table_values
from .render import fixed, render, table

VALUE_DECIMALS = 3
RATIO_DECIMALS = 2
ERRATIC_MARK, ERRATIC_MARK_TEX, MISSING_TEX = "†", "$^\\dagger$", "--"
EXTRAS = ("RMSE", "max_err_last5")  # stored per run, scalar or per output, shown in the 2x2 tables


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
        text += f"{mark} [{fixed(v['band'][0], v['decimals'])}, {fixed(v['band'][1], v['decimals'])}]"
    return text


def _columns(m: int, extras=()) -> List[tuple]:
    """(column, metric, 0-based channel or None): IAE/IAU per channel, then each (name, per output)
    of `extras` a column per channel when stored per output, else one column."""
    cols = [(c, *split_metric_column(c)) for c in metric_columns(m)]
    cols = [(c, kind, channel - 1) for c, kind, channel in cols]
    for name, per_output in extras:
        cols += [(metric_column(name, i + 1), name, i) for i in range(m)] if per_output else [(name, name, None)]
    return cols


def _cell(frame: pd.DataFrame, reps: dict, case, pair, cols: List[tuple]) -> dict:
    """A cell's class, counts as the CSVs and Markdown print them (none for a cell without runs), and
    per column {ours, decimals, band} over its ok runs."""
    rows = cell_runs(frame, case, pair)
    klass = getattr(reps.get(tuple(rows.iloc[0][CELL])) if not rows.empty else None, "klass", None)
    ok, values = rows[rows["status"] == "ok"], {}
    for col, attr, i in cols:
        if ok.empty or (i is not None and i >= channels(frame, rows)):
            values[col] = {"ours": None, "decimals": VALUE_DECIMALS, "band": None}
            continue
        if attr in ("IAE", "IAU"):
            samples = table_values(frame, rows, attr)[:, i]
        elif i is None:  # a scalar metric, or the one channel of a single-output plant
            samples = ok.reindex(columns=[attr if attr in ok.columns else metric_column(attr, 1)]).to_numpy(float)
        else:
            samples = ok[col].to_numpy(dtype=float)
        values[col] = replicas_mod.display(samples.ravel(), klass, VALUE_DECIMALS)
    n, n_ok = len(rows), len(ok)
    csv = {"runs_ok": n_ok, "runs_total": n, "class": klass or "", "diverged_share": f"{(n - n_ok) / n:.4g}"} \
        if n else dict.fromkeys(("runs_ok", "runs_total", "class", "diverged_share"), "")
    return {"values": values, "klass": klass, "runs": f"{n_ok}/{n}" if n else None, "csv": csv,
            "replicas": f"{klass} {ERRATIC_MARK}" if klass == replicas_mod.ERRATIC else klass}


def _csv_value(col: str, v: dict) -> dict:
    """A measured column for CSV: the median and, for an erratic cell, its p5 and p95."""
    band = [fixed(b, v["decimals"]) for b in v["band"]] if v["band"] is not None else ["", ""]
    return {col: fixed(v["ours"], v["decimals"]), f"{col}_p5": band[0], f"{col}_p95": band[1]}


def _readings(frame: pd.DataFrame) -> str:
    return ", ".join(sorted({reading(frame, rows) for _, rows in frame.groupby(CELL)})) or "integral"


# --------------------------------------------------------------------------- Table 1
def table1_frames(frame: pd.DataFrame, reps: dict) -> Dict[str, pd.DataFrame]:
    """Table 1 as each form prints it: "csv" (a column per number), "md" and "tex" (values with their
    band); a row per (case, side) of the paper's cases and any other case found."""
    in_pair = [side_of(a, c) is not None for a, c in zip(frame["approximator"], frame["controller"])]
    cols = _columns(max([channels(frame, rows) for _, rows in frame[in_pair].groupby(CELL)], default=2))
    out, erratic = {"csv": [], "md": [], "tex": []}, False
    for case in sorted(set(paper_values.CASES) | {case_number(c) for c in frame["case"].unique()} - {None}):
        for side in SIDES:
            cell = _cell(frame, reps, case, PAIR[side], cols)
            csv = {"case": case, "controller": SIDE_LABEL[side], "approximator_kind": PAIR[side][0],
                   "controller_kind": PAIR[side][1], **cell["csv"]}
            md = {"Case": case, "Controller": SIDE_LABEL[side], "Runs ok": cell["runs"], "Replicas": cell["replicas"]}
            tex = {"Case": case, "Controller": SIDE_LABEL[side], "Runs ok": cell["runs"]}
            for col, kind, i in cols:
                v, paper = cell["values"][col], paper_values.value(case, side, col)
                has_ratio = v["ours"] is not None and paper and not math.isnan(v["ours"])
                ratio = fixed(v["ours"] / paper if has_ratio else None, ratio_decimals(v["decimals"], paper))
                printed = paper_values.printed(case, side, col)
                csv.update({**_csv_value(col, v), f"{col}_paper": printed or "", f"{col}_ratio": ratio})
                md.update({f"{col} ours": value_text(v), f"{col} paper": printed, f"{col} ours/paper": ratio})
                head = f"{kind}$_{{{i + 1}}}$"
                tex.update({(head, "ours"): value_text(v, ERRATIC_MARK_TEX), (head, "paper"): printed,
                            (head, "ratio"): ratio})
            for form, row in (("csv", csv), ("md", md), ("tex", tex)):
                out[form].append(row)
            erratic = erratic or cell["klass"] == replicas_mod.ERRATIC
    return {**{form: pd.DataFrame(rows) for form, rows in out.items()}, "erratic": erratic}


def table1_latex(frame: pd.DataFrame) -> str:
    """Table 1 as a booktabs tabular: a column group (ours, paper, ratio) per metric."""
    frame.columns = pd.MultiIndex.from_tuples([c if isinstance(c, tuple) else (c, "") for c in frame.columns])
    tex = frame.astype(object).where(frame.notna() & (frame != ""), MISSING_TEX).to_latex(
        index=False, column_format="llr" + "r" * (frame.shape[1] - 3), multicolumn_format="c")
    # a rule under each metric's three columns, which to_latex does not draw
    rules = " ".join(f"\\cmidrule(lr){{{k}-{k + 2}}}" for k in range(4, frame.shape[1] + 1, 3))
    return tex.replace("\\\\\n", f"\\\\\n{rules}\n", 1)  # after the header's first row


# --------------------------------------------------------------------------- 2x2
def table_2x2_frames(frame: pd.DataFrame, reps: dict) -> Dict[str, pd.DataFrame]:
    """The 2x2 tables of every case, "csv" and "md", with the stored RMSE and max_err_last5 too."""
    m = max([channels(frame, rows) for _, rows in frame.groupby(CELL)], default=2)
    cols = _columns(m, [(name, m > 1 and metric_column(name, 1) in frame.columns) for name in EXTRAS])
    csv, md = [], []
    for case_name in case_names(frame):
        for approx in APPROXIMATORS:
            for ctrl in CONTROLLERS:
                cell = _cell(frame, reps, case_name, (approx, ctrl), cols)
                pair = SIDE_LABEL.get(side_of(approx, ctrl), "")
                csv.append({"case": case_name, "approximator": approx, "controller": ctrl, "paper_pair": pair,
                            **cell["csv"]})
                for c in cols:
                    csv[-1].update(_csv_value(c[0], cell["values"][c[0]]))
                md.append({"case": case_name, "approximator": f"`{approx}`", "controller": f"`{ctrl}`",
                           "paper pair": pair, "runs ok": cell["runs"], "replicas": cell["replicas"],
                           "erratic": cell["klass"] == replicas_mod.ERRATIC,
                           **{c[0]: value_text(cell["values"][c[0]]) for c in cols}})
    return {"csv": pd.DataFrame(csv), "md": pd.DataFrame(md)}


# --------------------------------------------------------------------------- write
def write_tables(frame: pd.DataFrame, out_dir, files: dict, reps: Optional[dict] = None) -> Dict[str, str]:
    """Table 1 and the 2x2 tables into `files` (path: text), and by name; `reps` the cells'
    replica classes (classified here if None)."""
    reps = replicas_mod.classify_all(frame) if reps is None else reps
    t1, t2 = table1_frames(frame, reps), table_2x2_frames(frame, reps)
    notes = {"mark": ERRATIC_MARK, "reading": _readings(frame), "value_decimals": VALUE_DECIMALS,
             "ratio_decimals": RATIO_DECIMALS}
    tables = {
        "table1.md": render("table1.md.j2", table=table(t1["md"], "llrl" + "r" * (t1["md"].shape[1] - 4)),
                            erratic=t1["erratic"], **notes),
        "table1.csv": t1["csv"].to_csv(index=False),
        "table1.tex": render("table1.tex.j2", tex=table1_latex(t1["tex"]), **notes),
        "table_2x2.md": render("table_2x2.md.j2", erratic=bool(t2["md"]["erratic"].any()), **notes, tables=[
            (case, table(g.drop(columns=["case", "erratic"]), "lllrl" + "r" * (g.shape[1] - 7)))
            for case, g in t2["md"].groupby("case", sort=False)]),
        "table_2x2.csv": t2["csv"].to_csv(index=False),
    }
    for name, text in tables.items():
        files[Path(out_dir) / name] = text
    return tables
